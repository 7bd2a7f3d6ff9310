//! Layout changes for conv1d (`shaders/pack.wgsl`): channel blocks of eight as two adjacent vec4s,
//! and zero-padded frame rows. Internal steps of [`crate::ops::conv1d`], covered by its tests.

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
    /// `out[n][cb][g][f][j] = x[n][8cb + j][g][f]`.
    Blocked = 0,
    /// `out[cb][n][g][f][j] = x[n][8cb + j][g][frames-1-f]`: a weight `(c_out, c_in, 1, width)`
    /// ready for the input gradient.
    TransposedReversed = 1,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub groups: u32,
    pub frames: u32,
    pub padded: u32,
    pub mode: u32,
    pub pad: u32,
    pub _p0: u32,
}

/// `x` viewed as `(batch, channels, groups, frames)`.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Dims {
    pub batch: usize,
    pub channels: usize,
    pub groups: usize,
    pub frames: usize,
}

/// A blocked copy of `x` with frames zero-padded to `padded`, and the dispatch that fills it.
pub fn blocks(gpu: &Gpu, layout: Layout, x: View<'_>, dims: Dims, padded: usize) -> Result<(Tensor, Dispatch)> {
    let len = dims.batch * dims.channels.div_ceil(BLOCK) * BLOCK * dims.groups * padded;
    let out = Tensor::zeros(gpu, Shape::new(1, 1, len))?;
    let p = Params {
        batch: dims.batch as u32,
        channels: dims.channels as u32,
        groups: dims.groups as u32,
        frames: dims.frames as u32,
        padded: padded as u32,
        mode: layout as u32,
        pad: 0,
        _p0: 0,
    };
    let dispatch = gpu.dispatch(Kernel::PackBlocks, &p, &[x, out.view()], gpu.grid(groups_for(len / BLOCK)))?;
    Ok((out, dispatch))
}

/// A copy of `x` whose rows are `pad` zeros, the frames, then zeros up to `padded` (a multiple
/// of 4), and the dispatch that fills it.
pub fn frames(gpu: &Gpu, x: &Tensor, pad: usize, padded: usize) -> Result<(Tensor, Dispatch)> {
    let s = x.shape();
    let dims = Dims { batch: s.batch, channels: s.channels, groups: 1, frames: s.frames };
    rows(gpu, Rows::AsIs, x.view(), dims, pad, padded)
}

/// How [`taps`] lays a conv weight out.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Rows {
    /// `out[n][c][f] = x[n][c][f - pad]`.
    AsIs = 0,
    /// `out[c][n][f] = x[n][c][frames-1-f]`: a weight `(c_out, c_in, width)` as `(c_in, c_out,
    /// taps)`, time-reversed, ready for the input gradient.
    TransposedReversed = 1,
}

/// A conv weight `(c_out, c_in, width)` as rows of `taps` (a multiple of 4), zero past the width,
/// for conv1d's lanes kernels.
pub fn taps(
    gpu: &Gpu,
    rows_as: Rows,
    weight: View<'_>,
    c_out: usize,
    c_in: usize,
    width: usize,
    taps: usize,
) -> Result<(Tensor, Dispatch)> {
    let dims = Dims { batch: c_out, channels: c_in, groups: 1, frames: width };
    rows(gpu, rows_as, weight, dims, 0, taps)
}

fn rows(gpu: &Gpu, rows_as: Rows, x: View<'_>, dims: Dims, pad: usize, padded: usize) -> Result<(Tensor, Dispatch)> {
    let shape = match rows_as {
        Rows::AsIs => Shape::new(dims.batch, dims.channels, padded),
        Rows::TransposedReversed => Shape::new(dims.channels, dims.batch, padded),
    };
    let out = Tensor::zeros(gpu, shape)?;
    let p = Params {
        batch: dims.batch as u32,
        channels: dims.channels as u32,
        groups: 1,
        frames: dims.frames as u32,
        padded: padded as u32,
        mode: rows_as as u32,
        pad: pad as u32,
        _p0: 0,
    };
    let groups = gpu.grid(groups_for(out.len() / 4));
    let dispatch = gpu.dispatch(Kernel::PackFrames, &p, &[x, out.view()], groups)?;
    Ok((out, dispatch))
}
