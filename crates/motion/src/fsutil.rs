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
/// failure the temporary file is removed and `path` is left as it was. After a rename, the
/// temporary files of `path` that killed writers left behind are removed (see [`sweep`]).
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
    match &result {
        Ok(()) => sweep(path),
        Err(_) => {
            let _ = std::fs::remove_file(&tmp);
        }
    }
    result
}

/// Removes the temporary files of `path` (`.NAME.PID.tmp` beside it) whose writer is gone: a
/// process killed inside a write (SIGKILL, a power cut) leaves its own. A writer is gone when no
/// process has its pid (on Linux, no `/proc/PID`) or, where that cannot be asked, when its file
/// has not changed for an hour. Best effort: a file that cannot be read or removed stays.
pub fn sweep(path: &Path) {
    let Some(name) = path.file_name() else { return };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(directory_of(path)) else { return };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let pid = file.strip_prefix(&prefix).and_then(|rest| rest.strip_suffix(".tmp"));
        let Some(pid) = pid.and_then(|p| p.parse::<u32>().ok()) else { continue };
        if pid != std::process::id() && writer_gone(pid, &entry) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

fn writer_gone(pid: u32, entry: &std::fs::DirEntry) -> bool {
    if cfg!(target_os = "linux") {
        return !Path::new(&format!("/proc/{pid}")).exists();
    }
    let age = entry.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
    age.is_some_and(|age| age > std::time::Duration::from_secs(3600))
}

fn directory_of(path: &Path) -> &Path {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

fn temp_beside(path: &Path) -> std::io::Result<PathBuf> {
    let dir = directory_of(path);
    let name = path.file_name().ok_or_else(|| std::io::Error::other("the output path has no file name"))?;
    Ok(dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id())))
}
