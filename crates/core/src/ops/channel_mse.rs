//! Mean squared error over a range of channels against a target of that range's shape:
//! `shaders/channel_mse.wgsl`. Reference: [`crate::reference::channel_mse`]. The editor's trajectory
//! term (root velocities against a path) and content term (hidden units against a clip's), and,
//! weighted per value, a fix's term on the values it keeps (the mean over the weights).

use std::ops::Range;

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::ops::reduce::{self, Losses, chunking};
use crate::tensor::Tensor;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub first: u32,
    pub count: u32,
    pub chunk: u32,
    pub accumulate: u32,
    pub weighted: u32,
    pub scale: f32,
    pub _p1: u32,
    pub _p2: u32,
    pub _p3: u32,
}

/// Per-value weights of the target's shape, and their sum (which the mean divides by).
#[derive(Clone, Copy)]
pub struct Weights<'a> {
    pub values: &'a Tensor,
    pub sum: f32,
}

fn params(
    x: &Tensor,
    range: &Range<usize>,
    target: &Tensor,
    weights: Option<Weights<'_>>,
    weight: f32,
    accumulate: bool,
) -> Result<Params> {
    let s = x.shape();
    let expected = s.with_channels(range.len());
    if range.end > s.channels || range.is_empty() {
        return Err(shape_error("channel_mse range", format!("channels within 0..{}", s.channels), range));
    }
    if target.shape() != expected {
        return Err(shape_error("channel_mse target", expected, target.shape()));
    }
    if let Some(w) = weights.filter(|w| w.values.shape() != expected) {
        return Err(shape_error("channel_mse weights", expected, w.values.shape()));
    }
    let count = weights.map_or(expected.len() as f32, |w| w.sum.max(f32::MIN_POSITIVE));
    Ok(Params {
        batch: s.batch as u32,
        channels: s.channels as u32,
        frames: s.frames as u32,
        first: range.start as u32,
        count: range.len() as u32,
        chunk: chunking(expected.len()).0 as u32,
        accumulate: u32::from(accumulate),
        weighted: u32::from(weights.is_some()),
        scale: weight / count,
        _p1: 0,
        _p2: 0,
        _p3: 0,
    })
}

/// `losses[slot] = weight * mean((x[:, range, :] - target)^2)`; target `(batch, range.len(), frames)`.
pub fn forward(
    gpu: &Gpu,
    x: &Tensor,
    range: Range<usize>,
    target: &Tensor,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    forward_weighted(gpu, x, range, target, None, weight, losses, slot)
}

/// With `weights`: `weight * sum(w (x - target)^2) / sum(w)`.
#[allow(clippy::too_many_arguments)]
pub fn forward_weighted(
    gpu: &Gpu,
    x: &Tensor,
    range: Range<usize>,
    target: &Tensor,
    weights: Option<Weights<'_>>,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(x, &range, target, weights, weight, false)?;
    let count = target.len();
    let partials = reduce::partials_for(gpu, count)?;
    let groups = gpu.grid(groups_for(partials.len()));
    let w = weights.map_or(target, |w| w.values);
    let views = [x.view(), target.view(), partials.view(), w.view()];
    // Unweighted, the target stands in for the weights binding, which the kernel then never reads.
    let partial = gpu.dispatch(Kernel::ChannelMseForward, &p, &views, groups)?;
    Ok([partial, reduce::sum(gpu, &partials, p.scale, losses, slot)?])
}

/// The gradient into every element of `dx` (x's shape): inside the range `2 scale (x - target)`,
/// added to dx when `accumulate`; outside it dx is kept when accumulating and set to 0 otherwise.
pub fn backward(
    gpu: &Gpu,
    x: &Tensor,
    range: Range<usize>,
    target: &Tensor,
    weight: f32,
    dx: &Tensor,
    accumulate: bool,
) -> Result<Dispatch> {
    backward_weighted(gpu, x, range, target, None, weight, dx, accumulate)
}

/// With `weights`: inside the range `2 scale w (x - target)`, scale = weight / sum(w).
#[allow(clippy::too_many_arguments)]
pub fn backward_weighted(
    gpu: &Gpu,
    x: &Tensor,
    range: Range<usize>,
    target: &Tensor,
    weights: Option<Weights<'_>>,
    weight: f32,
    dx: &Tensor,
    accumulate: bool,
) -> Result<Dispatch> {
    let p = params(x, &range, target, weights, weight, accumulate)?;
    if dx.shape() != x.shape() {
        return Err(shape_error("channel_mse gradient", x.shape(), dx.shape()));
    }
    let groups = gpu.grid(groups_for(x.len()));
    // Unweighted, the target stands in for the weights binding, which the kernel then never reads.
    let w = weights.map_or(target, |w| w.values);
    gpu.dispatch(Kernel::ChannelMseBackward, &p, &[x.view(), target.view(), dx.view(), w.view()], groups)
}
