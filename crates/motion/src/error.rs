//! Typed errors of the motion crate. Every error about a file names the file, and the line where
//! one is known, so a user can open it and look.

use std::fmt;
use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Bvh(#[from] BvhError),

    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{path}: joint map: {problem}")]
    JointMap { path: PathBuf, problem: String },

    #[error(
        "{path}: the skeleton could not be mapped automatically: {problem}. Write a joint map \
         (`manifold joint-map {path} --out map.toml` fills in what was found) and pass it as --skeleton"
    )]
    Unmapped { path: PathBuf, problem: String, unmapped: Box<crate::automap::Unmapped> },

    #[error("{path}: the joint map leaves required joints unmapped: {missing}")]
    UnmappedJoints { path: PathBuf, missing: String },

    #[error("{path}: {problem}")]
    Unusable { path: PathBuf, problem: String },

    #[error("{path}: {problem}")]
    Dataset { path: PathBuf, problem: String },
}

/// Something a BVH file does against the letter of the format that the reader accepted and a user
/// should hear of: a row count Blender's importer reads too, or a last row cut short, which it
/// refuses. `line` is 1-based.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BvhWarning {
    pub path: PathBuf,
    pub line: usize,
    pub kind: BvhWarningKind,
}

impl fmt::Display for BvhWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.path.display(), self.line, self.kind)
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BvhWarningKind {
    #[error("the header says {declared} frames but the file has {found} motion rows; all {found} are read")]
    RowCount { declared: usize, found: usize },
    #[error(
        "the last motion row has {found} of its {expected} values, so the file was cut short; that row is left out"
    )]
    CutRow { found: usize, expected: usize },
    #[error(
        "{rows} motion row(s) are wrapped over more than one line, from this line on; each is read as one row, as its values add up to one"
    )]
    WrappedRows { rows: usize },
}

/// A BVH file that cannot be read. `line` is 1-based.
#[derive(Debug, thiserror::Error)]
pub struct BvhError {
    pub path: PathBuf,
    pub line: Option<usize>,
    pub kind: BvhErrorKind,
}

impl fmt::Display for BvhError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}: {}", self.path.display(), self.kind),
            None => write!(f, "{}: {}", self.path.display(), self.kind),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BvhErrorKind {
    #[error("cannot read the file: {0}")]
    Io(#[from] std::io::Error),
    #[error("expected {expected}, found {found}")]
    Syntax { expected: &'static str, found: String },
    #[error("the file ends inside the {section}")]
    UnexpectedEnd { section: &'static str },
    #[error("{what} is {value}, more than the limit of {limit}; is this really a BVH file?")]
    TooLarge { what: &'static str, value: u64, limit: u64 },
    #[error("`{token}` is not a number")]
    NotANumber { token: String },
    #[error("`{token}` is not finite; the capture has a bad value here")]
    NotFinite { token: String },
    #[error("the file declares zero frames; there is no motion to use")]
    ZeroFrames,
    #[error("the frame time {0} s is not a positive, finite number of seconds")]
    FrameTime(f64),
    #[error("motion row has {found} values but the hierarchy declares {expected} channels")]
    RowLength { found: usize, expected: usize },
    #[error("the header says {expected} frames but the file has no motion rows")]
    NoRows { expected: usize },
    #[error("joint `{joint}` has unsupported channels `{channels}`: {reason}")]
    ChannelOrder { joint: String, channels: String, reason: &'static str },
    #[error("joint name `{0}` appears twice; joint names must be unique")]
    DuplicateJoint(String),
    #[error("ROOT `{0}` inside another joint's braces: a ROOT starts a hierarchy of its own, after the last closes")]
    NestedRoot(String),
}
