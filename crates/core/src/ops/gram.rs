//! Gram matrices per batch item, for style transfer: `shaders/gram.wgsl`. Reference: [`crate::reference::gram`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::tensor::{Shape, Tensor};

const WG: u32 = Kernel::GramForward.workgroup_size();

/// Whether G is divided by the number of frames. Holden's style transfer uses `Sum` (spec §1.11).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum GramScale {
    Sum,
    PerFrame,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub scale: f32,
    pub accumulate: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

fn params(h: Shape, g: &Tensor, scale: GramScale, accumulate: bool) -> Result<Params> {
    let expected = Shape::new(h.batch, h.channels, h.channels);
    if g.shape() != expected {
        return Err(shape_error("gram", expected, g.shape()));
    }
    Ok(Params {
        batch: h.batch as u32,
        channels: h.channels as u32,
        frames: h.frames as u32,
        scale: match scale {
            GramScale::Sum => 1.0,
            GramScale::PerFrame => 1.0 / h.frames as f32,
        },
        accumulate: u32::from(accumulate),
        _p0: 0,
        _p1: 0,
        _p2: 0,
    })
}

/// h `(batch, channels, frames)` to g `(batch, channels, channels)`.
pub fn forward(gpu: &Gpu, scale: GramScale, h: &Tensor, g: &Tensor) -> Result<Dispatch> {
    let p = params(h.shape(), g, scale, false)?;
    let groups = [p.channels.div_ceil(WG), p.channels, p.batch];
    gpu.dispatch(Kernel::GramForward, &p, &[h.view(), g.view()], groups)
}

/// dg `(batch, channels, channels)` to dh `(batch, channels, frames)`; overwrites dh, or adds to it
/// when `accumulate` (the editor's style term adds to the decoder's gradient).
pub fn backward(
    gpu: &Gpu,
    scale: GramScale,
    h: &Tensor,
    dg: &Tensor,
    dh: &Tensor,
    accumulate: bool,
) -> Result<Dispatch> {
    let p = params(h.shape(), dg, scale, accumulate)?;
    if dh.shape() != h.shape() {
        return Err(shape_error("gram gradient", h.shape(), dh.shape()));
    }
    let groups = [p.frames.div_ceil(WG), p.channels, p.batch];
    gpu.dispatch(Kernel::GramBackward, &p, &[h.view(), dg.view(), dh.view()], groups)
}
