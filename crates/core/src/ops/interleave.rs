//! The epilogue of a decoder whose spread depool is folded into its convolution:
//! `shaders/interleave.wgsl`. Reference: [`crate::reference::interleave`].
//!
//! The convolution runs at half rate and writes the even and the odd output frames as two planes of
//! channels, y `(batch, 2 channels, frames / 2)`; this interleaves them into v `(batch, channels,
//! frames)` and applies a per-channel `scale` and `offset` (out of normalised space).

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::tensor::{Shape, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub _p0: u32,
}

fn params(v: Shape, y: Shape, scale: View<'_>) -> Result<Params> {
    let expected = Shape::new(v.batch, 2 * v.channels, v.frames / 2);
    if v.frames % 2 != 0 || y != expected {
        return Err(shape_error("interleave", expected, y));
    }
    if scale.size != (v.channels * 4) as u64 {
        return Err(shape_error("interleave scale", v.channels, scale.size / 4));
    }
    Ok(Params { batch: v.batch as u32, channels: v.channels as u32, frames: v.frames as u32, _p0: 0 })
}

/// `v[n, c, 2s + p] = y[n, p C + c, s] scale[c] + offset[c]`.
pub fn forward(gpu: &Gpu, y: &Tensor, scale: View<'_>, offset: View<'_>, v: &Tensor) -> Result<Dispatch> {
    let p = params(v.shape(), y.shape(), scale)?;
    if offset.size != scale.size {
        return Err(shape_error("interleave offset", p.channels, offset.size / 4));
    }
    let groups = gpu.grid(groups_for(v.len()));
    gpu.dispatch(Kernel::InterleaveForward, &p, &[y.view(), scale, offset, v.view()], groups)
}

/// `dy[n, p C + c, s] = dv[n, c, 2s + p] scale[c]`, overwriting dy.
pub fn backward(gpu: &Gpu, dv: &Tensor, scale: View<'_>, dy: &Tensor) -> Result<Dispatch> {
    let p = params(dv.shape(), dy.shape(), scale)?;
    let groups = gpu.grid(groups_for(dv.len()));
    gpu.dispatch(Kernel::InterleaveBackward, &p, &[scale, dv.view(), dy.view()], groups)
}
