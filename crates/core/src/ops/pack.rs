//! Channel blocking for conv1d (`shaders/pack.wgsl`): eight channels of a frame as two adjacent vec4s.
//! An internal step of [`crate::ops::conv1d`]; its correctness is covered by conv1d's tests.

use bytemuck::{Pod, Zeroable};

use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::tensor::{Shape, Tensor};

/// Channels per block (`BLOCK` in conv1d.wgsl).
pub const BLOCK: usize = 8;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Layout {
    /// `out[n][cb][t][j] = x[n][8cb + j][t]`.
    Blocked = 0,
    /// `out[cb][n][frames-1-t][j] = x[n][8cb + j][t]`: a weight `(c_out, c_in, width)` ready for
    /// the input gradient.
    TransposedReversed = 1,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub mode: u32,
}

/// Floats a packed copy of `shape` takes: channels rounded up to whole blocks.
pub fn packed_len(shape: Shape) -> usize {
    shape.batch * shape.channels.div_ceil(BLOCK) * BLOCK * shape.frames
}

/// A buffer for the packed copy of `shape` and the dispatch that fills it from `x`.
pub fn blocks(gpu: &Gpu, layout: Layout, x: View<'_>, shape: Shape) -> Result<(Tensor, Dispatch)> {
    let out = Tensor::zeros(gpu, Shape::new(1, 1, packed_len(shape)))?;
    let p = Params {
        batch: shape.batch as u32,
        channels: shape.channels as u32,
        frames: shape.frames as u32,
        mode: layout as u32,
    };
    let groups = gpu.grid(groups_for(packed_len(shape) / BLOCK));
    let dispatch = gpu.dispatch(Kernel::PackBlocks, &p, &[x, out.view()], groups)?;
    Ok((out, dispatch))
}
