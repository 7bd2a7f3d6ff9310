//! A per-channel bias added in place, for layers whose bias is not fused into a conv (the tied
//! decoders): `shaders/bias.wgsl`. Reference: [`crate::reference::bias`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::{WG, groups_for};
use crate::tensor::{Shape, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub accumulate: u32,
    pub scale: f32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

fn params(shape: Shape, b: View<'_>, scale: f32, accumulate: bool) -> Result<Params> {
    if b.size != (shape.channels * 4) as u64 {
        return Err(shape_error("bias", shape.channels, b.size / 4));
    }
    Ok(Params {
        batch: shape.batch as u32,
        channels: shape.channels as u32,
        frames: shape.frames as u32,
        accumulate: u32::from(accumulate),
        scale,
        _p0: 0,
        _p1: 0,
        _p2: 0,
    })
}

/// `x[n, c, t] += scale * b[c]`, in place.
pub fn forward(gpu: &Gpu, x: &Tensor, b: View<'_>, scale: f32) -> Result<Dispatch> {
    let p = params(x.shape(), b, scale, false)?;
    gpu.dispatch(Kernel::BiasForward, &p, &[x.view(), b], gpu.grid(groups_for(x.len())))
}

/// `db[c] = scale * sum_{n,t} dy[n, c, t]`; overwrites, or adds when `accumulate`.
pub fn backward(gpu: &Gpu, dy: &Tensor, scale: f32, db: View<'_>, accumulate: bool) -> Result<Dispatch> {
    let p = params(dy.shape(), db, scale, accumulate)?;
    gpu.dispatch(Kernel::BiasBackward, &p, &[dy.view(), db], [p.channels.div_ceil(WG), 1, 1])
}
