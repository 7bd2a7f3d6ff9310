//! `manifold edit --constraints` files: TOML tables of pinned joints, as the user writes them
//! (the input file's joint names, frames, units and axes). Checking them against a clip, and
//! turning them into feature channels, is the editor's job.
//!
//! ```toml
//! [[pin]]
//! joint = "RightHand"     # as named in the input file
//! frames = [100, 120]     # the input file's own frames, inclusive
//! position = [x, y, z]    # in the input file's units and axes
//! space = "world"         # or "root": relative to the hips, heading removed
//! weight = 1
//! ```

use std::path::Path;

use crate::error::{Error, Result};

/// Largest constraints file read, and most pins in one.
pub const MAX_BYTES: u64 = 1 << 20;
pub const MAX_PINS: usize = 10_000;

/// One `[[pin]]` table, unchecked against any clip.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinSpec {
    pub joint: String,
    pub frames: [usize; 2],
    pub position: [f64; 3],
    #[serde(default = "world")]
    pub space: String,
    #[serde(default = "one")]
    pub weight: f64,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Constraints {
    #[serde(default)]
    pin: Vec<PinSpec>,
}

fn world() -> String {
    "world".into()
}

fn one() -> f64 {
    1.0
}

fn bad(path: &Path, problem: String) -> Error {
    Error::Unusable { path: path.into(), problem }
}

/// Reads a constraints file of at most [`MAX_BYTES`].
pub fn read(path: &Path) -> Result<Vec<PinSpec>> {
    let io = |source| Error::Io { path: path.into(), source };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_BYTES {
        return Err(bad(path, format!("{size} bytes; a constraints file is at most {MAX_BYTES}")));
    }
    parse(&std::fs::read_to_string(path).map_err(io)?, path)
}

/// The pins of a constraints file's text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Vec<PinSpec>> {
    if text.len() as u64 > MAX_BYTES {
        return Err(bad(path, format!("{} bytes; a constraints file is at most {MAX_BYTES}", text.len())));
    }
    let parsed: Constraints = toml::from_str(text).map_err(|e| bad(path, e.to_string()))?;
    if parsed.pin.len() > MAX_PINS {
        return Err(bad(path, format!("{} pins; at most {MAX_PINS}", parsed.pin.len())));
    }
    Ok(parsed.pin)
}
