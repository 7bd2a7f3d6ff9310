//! Errors of the model crate.

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Gpu(#[from] manifold_core::Error),
    #[error(transparent)]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    #[error(transparent)]
    Motion(#[from] manifold_motion::Error),
    #[error("{0}")]
    Train(String),
}
