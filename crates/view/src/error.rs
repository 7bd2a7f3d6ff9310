//! Errors of the viewer crate.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Motion(#[from] manifold_motion::Error),
    #[error("{path}: {problem}")]
    Input { path: PathBuf, problem: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("the picture could not be made: {0}")]
    Render(String),
}
