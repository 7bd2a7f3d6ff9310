//! Manifold's motion data, with no GPU in it: BVH in and out, skeletons and forward kinematics,
//! retargeting onto the canonical 22-joint skeleton, the original 73-channel features and back,
//! windows, normalisation and datasets.

pub mod automap;
pub mod bvh;
pub mod canonical;
pub mod clip;
pub mod constraints;
pub mod dataset;
pub mod error;
pub mod features;
pub mod fsutil;
pub mod ik;
pub mod layout;
pub mod metrics;
pub mod path;
pub mod resample;
pub mod retarget;
pub mod skeleton;
pub mod synth;
pub mod window;

pub use error::{BvhError, BvhErrorKind, BvhWarning, BvhWarningKind, Error, Result};
pub use skeleton::{Channel, Joint, Motion, Pose, Skeleton};
