//! BVH in and out: our own small parser and writer (README, "Dependencies", says why not `bvh_anim`).
//!
//! The reader rejects, with the file, the line and the problem: motion rows whose value count does not
//! match the hierarchy's channels, non-finite values, zero frames or no motion rows, unsupported
//! channel layouts, duplicate joint names, and sizes past [`Limits`]. It never panics and never
//! allocates more than the file's own size suggests.
//!
//! What Blender's importer, the client our output is checked against, reads, it reads too, and says
//! so in a [`BvhWarning`] (`read_noting`): a row count other than `Frames:` declares (every row is
//! read), and, where Blender gives up, a last row cut short (it is left out). Keywords are read in any case, and a file may
//! hold several hierarchies, each under its own ROOT, as Blender reads them.

use std::io::Read;
use std::path::Path;

use crate::error::{BvhError, BvhErrorKind, BvhWarning};
use crate::skeleton::Motion;

mod parser;
mod writer;

pub use writer::{to_string, write};

/// Sizes past which a file is refused rather than read.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub max_bytes: u64,
    pub max_joints: usize,
    pub max_frames: usize,
}

impl Default for Limits {
    fn default() -> Self {
        // 1 GiB of text, 1024 joints, 24 hours at 60 fps.
        Limits { max_bytes: 1 << 30, max_joints: 1024, max_frames: 24 * 3600 * 60 }
    }
}

/// Reads a BVH file; what it accepted against the letter of the format is dropped ([`read_noting`]
/// keeps it).
pub fn read(path: &Path) -> Result<Motion, BvhError> {
    read_with(path, Limits::default())
}

pub fn read_with(path: &Path, limits: Limits) -> Result<Motion, BvhError> {
    read_noting(path, limits).map(|(motion, _)| motion)
}

/// Reads a BVH file, with what it accepted against the letter of the format, for the user to hear.
pub fn read_noting(path: &Path, limits: Limits) -> Result<(Motion, Vec<BvhWarning>), BvhError> {
    let fail = |kind| BvhError { path: path.to_path_buf(), line: None, kind };
    let file = std::fs::File::open(path).map_err(|e| fail(e.into()))?;
    let size = file.metadata().map_err(|e| fail(e.into()))?.len();
    if size > limits.max_bytes {
        return Err(fail(BvhErrorKind::TooLarge {
            what: "the file size in bytes",
            value: size,
            limit: limits.max_bytes,
        }));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    file.take(limits.max_bytes + 1).read_to_end(&mut bytes).map_err(|e| fail(e.into()))?;
    parse_noting(&String::from_utf8_lossy(&bytes), path, limits)
}

/// Parses BVH text; `path` only names the source in errors.
pub fn parse(text: &str, path: &Path) -> Result<Motion, BvhError> {
    parse_with(text, path, Limits::default())
}

pub fn parse_with(text: &str, path: &Path, limits: Limits) -> Result<Motion, BvhError> {
    parse_noting(text, path, limits).map(|(motion, _)| motion)
}

/// Parses BVH text, with what it accepted against the letter of the format; `path` only names the
/// source in errors.
pub fn parse_noting(text: &str, path: &Path, limits: Limits) -> Result<(Motion, Vec<BvhWarning>), BvhError> {
    parser::parse(text, path, limits)
}
