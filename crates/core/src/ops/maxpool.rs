//! Max-pool x2 over frames, storing the argmax: `shaders/maxpool.wgsl`. Reference: [`crate::reference::maxpool`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::tensor::{Indices, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub pairs: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

fn params(x: &Tensor, y: &Tensor, argmax: &Indices) -> Result<Params> {
    let shape = x.shape();
    if shape.frames % 2 != 0 {
        return Err(shape_error("maxpool", "an even number of frames", shape));
    }
    let pooled = shape.with_frames(shape.frames / 2);
    if y.shape() != pooled {
        return Err(shape_error("maxpool output", pooled, y.shape()));
    }
    if argmax.len() != pooled.len() {
        return Err(shape_error("maxpool switches", pooled.len(), argmax.len()));
    }
    Ok(Params { pairs: pooled.len() as u32, _p0: 0, _p1: 0, _p2: 0 })
}

/// x `(batch, channels, frames)` to y `(batch, channels, frames/2)`, argmax 0/1 per output.
pub fn forward(gpu: &Gpu, x: &Tensor, y: &Tensor, argmax: &Indices) -> Result<Dispatch> {
    let p = params(x, y, argmax)?;
    let groups = gpu.grid(groups_for(p.pairs as usize));
    gpu.dispatch(Kernel::MaxPoolForward, &p, &[x.view(), y.view(), argmax.view()], groups)
}

/// dy `(batch, channels, frames/2)` to dx `(batch, channels, frames)` through the stored argmax.
pub fn backward(gpu: &Gpu, dy: &Tensor, argmax: &Indices, dx: &Tensor) -> Result<Dispatch> {
    let p = params(dx, dy, argmax)?;
    let groups = gpu.grid(groups_for(p.pairs as usize));
    gpu.dispatch(Kernel::MaxPoolBackward, &p, &[dy.view(), argmax.view(), dx.view()], groups)
}
