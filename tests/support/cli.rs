//! Running the built `manifold` binary as a user does, in scratch folders of its own.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn manifold(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_manifold")).args(args).output().expect("the manifold binary runs")
}

/// The binary run from `dir`, for commands that write beside themselves.
pub fn manifold_in(dir: &std::path::Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_manifold")).current_dir(dir).args(args).output().expect("the manifold binary runs")
}

pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// An empty folder for one test, named after it and this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("manifold-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
