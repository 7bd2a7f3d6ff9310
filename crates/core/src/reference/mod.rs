//! Plain-loop CPU references, one module per op with the same names as [`crate::ops`]. They are the
//! specification: obvious loops, f32 in and out, f64 accumulation where sums are long. Never optimised.

pub mod activation;
pub mod adam;
pub mod bias;
pub mod bone_length;
pub mod channel_mse;
pub mod conv1d;
pub mod depool;
pub mod dropout;
pub mod foot_sliding;
pub mod gram;
pub mod interleave;
pub mod l1;
pub mod maxpool;
pub mod mse;
pub mod pin;
pub mod root_path;
