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

/// Puts the keys of a safetensors header in sorted order, so that the same tensors and metadata
/// give the same bytes: the safetensors crate writes its `__metadata__` from a hash map, whose
/// order changes from run to run. `file` is a whole safetensors file's bytes, or just its first
/// 8 + header bytes. The header keeps its length (the same JSON reordered, padded with spaces as
/// the crate pads it); one that cannot be read is left as it is.
pub fn sort_safetensors_header(file: &mut [u8]) {
    use std::collections::BTreeMap;
    let Some(length) = file.get(..8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or_default())) else {
        return;
    };
    let Some(header) = usize::try_from(length).ok().and_then(|n| file.get_mut(8..8usize.checked_add(n)?)) else {
        return;
    };
    let Ok(mut top) = serde_json::from_slice::<BTreeMap<String, serde_json::Value>>(header) else { return };
    if let Some(serde_json::Value::Object(meta)) = top.get_mut("__metadata__") {
        let sorted: BTreeMap<String, serde_json::Value> = std::mem::take(meta).into_iter().collect();
        *meta = sorted.into_iter().collect();
    }
    let Ok(json) = serde_json::to_vec(&top) else { return };
    if json.len() <= header.len() {
        header[..json.len()].copy_from_slice(&json);
        header[json.len()..].fill(b' ');
    }
}

/// [`sort_safetensors_header`] on a file on disk, rewriting its header in place.
pub fn sort_safetensors_header_of(path: &Path) -> std::io::Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = std::fs::OpenOptions::new().read(true).write(true).open(path)?;
    let size = file.metadata()?.len();
    let mut head = [0u8; 8];
    file.read_exact(&mut head)?;
    let length = u64::from_le_bytes(head);
    // A header is never more than the file, and the crate refuses ones past 100 MB.
    if length > size.saturating_sub(8) || length > 100 << 20 {
        return Ok(());
    }
    let mut bytes = vec![0u8; 8 + length as usize];
    bytes[..8].copy_from_slice(&head);
    file.read_exact(&mut bytes[8..])?;
    sort_safetensors_header(&mut bytes);
    file.seek(SeekFrom::Start(8))?;
    file.write_all(&bytes[8..])?;
    file.sync_all()
}
