//! Finding `../shared/data` through `MANIFOLD_SHARED`. Unset, a test prints by name that it did not
//! run and why; set, a missing file is a failure that says where it looked.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared file at `relative`, or `None` (after saying so) when `MANIFOLD_SHARED` is unset.
pub fn shared_file(test: &str, relative: &str) -> Option<PathBuf> {
    let path = shared_path(test, relative)?;
    assert!(path.is_file(), "{test}: MANIFOLD_SHARED is set but {} does not exist", path.display());
    Some(path)
}

/// The shared folder at `relative`, like [`shared_file`].
pub fn shared_dir(test: &str, relative: &str) -> Option<PathBuf> {
    let path = shared_path(test, relative)?;
    assert!(path.is_dir(), "{test}: MANIFOLD_SHARED is set but {} is not a folder", path.display());
    Some(path)
}

/// The `.bvh` files in `dir`, sorted by path.
pub fn bvh_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    files.sort();
    files
}

fn shared_path(test: &str, relative: &str) -> Option<PathBuf> {
    let Some(root) = std::env::var_os("MANIFOLD_SHARED") else {
        not_run(test, "MANIFOLD_SHARED is unset (set it to the folder that holds data/, e.g. ../shared)");
        return None;
    };
    Some(PathBuf::from(root).join(relative))
}

/// Says on stderr, past the harness's capture, that `test` did not run.
pub fn not_run(test: &str, why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{test}: not run: {why}");
}
