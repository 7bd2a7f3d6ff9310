//! Writing files so that a crash never leaves a half-written one behind.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to a temporary file beside `path`, syncs it, then renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    replace_with(path, |tmp| {
        let mut file = std::fs::File::create(tmp)?;
        file.write_all(bytes)?;
        file.sync_all()
    })
}

/// Runs `write` on a temporary path beside `path`, then renames the result over `path`. On any
/// failure the temporary file is removed and `path` is left as it was.
///
/// `MANIFOLD_WRITE_PAUSE_MS`, for fault tests only, holds the finished temporary file that many
/// milliseconds before the rename, so that a test's SIGKILL can land inside a write
/// (`tests/cli.rs`, `train_survives_kill_9_at_any_moment`).
pub fn replace_with(path: &Path, write: impl FnOnce(&Path) -> std::io::Result<()>) -> std::io::Result<()> {
    let tmp = temp_beside(path)?;
    let pause = || {
        let ms = std::env::var("MANIFOLD_WRITE_PAUSE_MS").ok().and_then(|v| v.parse::<u64>().ok());
        if let Some(ms) = ms {
            std::thread::sleep(std::time::Duration::from_millis(ms.min(10_000)));
        }
    };
    let result = write(&tmp).map(|()| pause()).and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn temp_beside(path: &Path) -> std::io::Result<PathBuf> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| std::io::Error::other("the output path has no file name"))?;
    Ok(dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id())))
}
