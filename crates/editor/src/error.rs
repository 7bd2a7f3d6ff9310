//! The editor's errors.

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Gpu(#[from] manifold_core::Error),

    #[error(transparent)]
    Model(#[from] manifold_model::Error),

    #[error(
        "editing needs a 2016 CAE (cae2016 or cae2016-tied), whose decoder is linear; `{0}` is not \
         (train one with `train cae --arch 2016`)"
    )]
    Unsupported(&'static str),

    #[error("{what}: {problem}")]
    Input { what: String, problem: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
