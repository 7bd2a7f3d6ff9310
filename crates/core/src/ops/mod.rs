//! GPU ops. Each module builds [`crate::Dispatch`]es for one WGSL file's entry points; a dispatch is
//! built once and recorded into every step that needs it.

pub mod activation;
pub mod adam;
pub mod bias;
pub mod bone_length;
pub mod channel_mse;
pub mod conv1d;
pub mod depool;
pub mod dropout;
pub mod fma;
pub mod foot_sliding;
pub mod gram;
pub mod interleave;
pub mod l1;
pub mod maxpool;
pub mod mse;
pub mod pack;
pub mod pin;
pub mod reduce;
pub mod root_path;

/// Workgroup size of every element-wise kernel (`const WG` in the WGSL files).
pub(crate) const WG: u32 = crate::kernels::Kernel::ActivationForward.workgroup_size();

/// Workgroups for one invocation per element.
pub(crate) fn groups_for(count: usize) -> u32 {
    (count as u32).div_ceil(WG)
}
