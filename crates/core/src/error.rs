//! The engine's typed errors. Binaries add context with anyhow; the library never panics on user input.

/// What the fix is when no adapter is found: the message every caller shows.
pub const NO_ADAPTER_FIX: &str = "install a Vulkan driver; on a machine without a GPU, Mesa's lavapipe \
     software Vulkan (Debian/Ubuntu: `sudo apt-get install mesa-vulkan-drivers`), or choose another \
     adapter with MANIFOLD_ADAPTER=<part of its name> or MANIFOLD_BACKEND=vulkan|metal|dx12|gl";

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("no GPU adapter found ({looked_for}); {fix}", fix = NO_ADAPTER_FIX)]
    NoAdapter { looked_for: String },

    #[error("MANIFOLD_BACKEND is `{0}`; use one of vulkan, metal, dx12 (this build has no OpenGL backend)")]
    UnknownBackend(String),

    #[error("could not open the device on adapter `{adapter}`: {message}")]
    RequestDevice { adapter: String, message: String },

    #[error("GPU validation error in {context}: {message}")]
    Validation { context: String, message: String },

    #[error("GPU out of memory in {context}; use a smaller batch or fewer frames")]
    OutOfMemory { context: String },

    #[error(
        "{what} needs {bytes} bytes, more than this device's max_storage_buffer_binding_size \
         of {limit} bytes; use a smaller batch or fewer frames"
    )]
    TooLarge { what: String, bytes: u64, limit: u64 },

    #[error("{what} needs {groups} workgroups in one dimension, over this device's limit of {limit}")]
    TooManyWorkgroups { what: String, groups: u64, limit: u32 },

    #[error("shape mismatch in {op}: expected {expected}, got {got}")]
    Shape { op: &'static str, expected: String, got: String },

    #[error("no parameter named `{0}` in the parameter store")]
    UnknownParameter(String),

    #[error("reading results back from the GPU failed: {0}")]
    Readback(String),

    #[error(
        "the loss is {value} at step {step}: training diverged; lower the learning rate, \
         check the input data for extreme values, or resume from the last checkpoint"
    )]
    NonFiniteLoss { step: u64, value: f32 },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Builds a shape error from anything printable.
pub(crate) fn shape_error(op: &'static str, expected: impl std::fmt::Debug, got: impl std::fmt::Debug) -> Error {
    Error::Shape { op, expected: format!("{expected:?}"), got: format!("{got:?}") }
}
