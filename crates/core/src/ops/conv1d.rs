//! Conv1d with zero "same" padding: `shaders/conv1d.wgsl`. Reference: [`crate::reference::conv1d`].
//!
//! Each op is three dispatches: pad the row the kernel slides along, block the eight-channel
//! multipliers (weights, or the output gradient), then the register-blocked correlation. Kernels
//! of at most 16 taps (the editor's folded decoder, the regressor's last layer) take the lanes
//! kernels (`shaders/conv1d_lanes.wgsl`) for the forward pass and the input gradient instead on
//! devices with subgroups, with the weights laid out as rows of taps rather than blocks:
//! [`uses_lanes`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::pack::{self, Dims, Layout, Rows};
use crate::tensor::{Shape, Tensor};

/// Channels an invocation owns (`BLOCK` in the WGSL).
const BLOCK: u32 = pack::BLOCK as u32;
const WG: u32 = Kernel::Conv1dForward.workgroup_size();
/// The lanes kernels' frames per workgroup (`TILE` in conv1d_lanes.wgsl; `tests/shaders.rs` holds
/// the two together).
pub const LANE_TILE: usize = 32;
/// Invocations (one channel each) per workgroup of the lanes kernels, and the widest kernel they take.
const LANES: u32 = Kernel::Conv1dForwardLanes.workgroup_size();
const LANE_TAPS: usize = 16;

/// A conv layer's weight shape: weight `(c_out, c_in, width)`, bias `(c_out)`.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Conv1d {
    pub c_in: usize,
    pub c_out: usize,
    /// Kernel width; odd, so "same" padding is symmetric.
    pub width: usize,
}

impl Conv1d {
    pub fn weight_len(&self) -> usize {
        self.c_out * self.c_in * self.width
    }

    /// Multiply-adds per output frame per batch item.
    pub fn macs_per_frame(&self) -> usize {
        self.weight_len()
    }
}

/// The WGSL `Params` struct, field for field.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq, Eq)]
pub struct Params {
    pub batch: u32,
    pub c_in: u32,
    pub c_out: u32,
    pub frames: u32,
    pub width: u32,
    pub pad: u32,
    pub accumulate: u32,
    pub padded: u32,
    pub taps: u32,
    pub frames4: u32,
    pub _p0: u32,
    pub _p1: u32,
}

impl Params {
    /// Checks `x` `(batch, c_in, frames)` against the layer and derives every padded size, for the
    /// lanes kernels when `lanes`.
    pub fn new(layer: Conv1d, x: Shape, accumulate: bool, lanes: bool) -> Result<Self> {
        if layer.width % 2 == 0 {
            return Err(shape_error("conv1d", "an odd kernel width", layer.width));
        }
        if x.channels != layer.c_in {
            return Err(shape_error("conv1d", format!("{} input channels", layer.c_in), x));
        }
        let taps = layer.width.next_multiple_of(4);
        let frames4 = x.frames.next_multiple_of(4);
        // The window of the last frame quad reaches taps past it, plus one vec4 of lookahead; the
        // lanes kernels' last tile reads the tile and 16 taps past it.
        let padded = if lanes { x.frames.next_multiple_of(LANE_TILE) + LANE_TAPS } else { frames4 + taps };
        Ok(Params {
            batch: x.batch as u32,
            c_in: layer.c_in as u32,
            c_out: layer.c_out as u32,
            frames: x.frames as u32,
            width: layer.width as u32,
            pad: (layer.width / 2) as u32,
            accumulate: u32::from(accumulate),
            padded: padded as u32,
            taps: taps as u32,
            frames4: frames4 as u32,
            _p0: 0,
            _p1: 0,
        })
    }
}

/// Whether [`forward`] and [`backward_input`] take the lanes kernels: kernels of at most 16 taps on
/// a device with subgroups of at least 8 ([`Gpu::subgroups`]). On lavapipe they ran the folded
/// decoder's convolutions several times faster than the frame-quads kernels (the README's speed
/// section). Decided by the layer and the device alone, so a layer always sums in the same order.
pub fn uses_lanes(gpu: &Gpu, layer: Conv1d) -> bool {
    gpu.subgroups() && layer.width <= LANE_TAPS
}

fn check_len(what: &'static str, view: View<'_>, len: usize) -> Result<()> {
    if view.size != (len * 4) as u64 {
        return Err(shape_error(what, len, view.size / 4));
    }
    Ok(())
}

fn check_shape(what: &'static str, tensor: &Tensor, expected: Shape) -> Result<()> {
    if tensor.shape() != expected {
        return Err(shape_error(what, expected, tensor.shape()));
    }
    Ok(())
}

/// `y = conv(x, weight) + bias`; x `(batch, c_in, frames)`, y `(batch, c_out, frames)`.
pub fn forward(
    gpu: &Gpu,
    layer: Conv1d,
    x: &Tensor,
    weight: View<'_>,
    bias: View<'_>,
    y: &Tensor,
) -> Result<[Dispatch; 3]> {
    let lanes = uses_lanes(gpu, layer);
    let p = Params::new(layer, x.shape(), false, lanes)?;
    check_len("conv1d weight", weight, layer.weight_len())?;
    check_len("conv1d bias", bias, layer.c_out)?;
    check_shape("conv1d output", y, x.shape().with_channels(layer.c_out))?;
    let (padded, pad) = pack::frames(gpu, x, p.pad as usize, p.padded as usize)?;
    if lanes {
        let (rows, lay) = pack::taps(gpu, Rows::AsIs, weight, layer.c_out, layer.c_in, layer.width, LANE_TAPS)?;
        let views = [padded.view(), rows.view(), bias, y.view()];
        let dispatch = gpu.dispatch(Kernel::Conv1dForwardLanes, &p, &views, lane_groups(&p, p.c_out))?;
        return Ok([pad, lay, dispatch]);
    }
    let dims = Dims { batch: 1, channels: layer.c_out, groups: layer.c_in, frames: layer.width };
    let (blocked, block) = pack::blocks(gpu, Layout::Blocked, weight, dims, p.taps as usize)?;
    let groups = [p.frames.div_ceil(4 * WG), p.c_out.div_ceil(BLOCK), p.batch];
    let views = [padded.view(), blocked.view(), bias, y.view()];
    Ok([pad, block, gpu.dispatch(Kernel::Conv1dForward, &p, &views, groups)?])
}

/// The lanes kernels' grid: eight channels of `c_dst` by frame tiles by batch.
fn lane_groups(p: &Params, c_dst: u32) -> [u32; 3] {
    [c_dst.div_ceil(LANES), p.frames.div_ceil(LANE_TILE as u32), p.batch]
}

/// `dx = dL/dx` from `dy`; dy `(batch, c_out, frames)`, dx `(batch, c_in, frames)`. Overwrites dx.
pub fn backward_input(gpu: &Gpu, layer: Conv1d, dy: &Tensor, weight: View<'_>, dx: &Tensor) -> Result<[Dispatch; 3]> {
    let lanes = uses_lanes(gpu, layer);
    let p = Params::new(layer, dx.shape(), false, lanes)?;
    check_len("conv1d weight", weight, layer.weight_len())?;
    check_shape("conv1d output gradient", dy, dx.shape().with_channels(layer.c_out))?;
    let (padded, pad) = pack::frames(gpu, dy, p.pad as usize, p.padded as usize)?;
    if lanes {
        let (rows, lay) =
            pack::taps(gpu, Rows::TransposedReversed, weight, layer.c_out, layer.c_in, layer.width, LANE_TAPS)?;
        let views = [padded.view(), rows.view(), dx.view()];
        let dispatch = gpu.dispatch(Kernel::Conv1dBackwardInputLanes, &p, &views, lane_groups(&p, p.c_in))?;
        return Ok([pad, lay, dispatch]);
    }
    let dims = Dims { batch: layer.c_out, channels: layer.c_in, groups: 1, frames: layer.width };
    let (blocked, block) = pack::blocks(gpu, Layout::TransposedReversed, weight, dims, p.taps as usize)?;
    let groups = [p.frames.div_ceil(4 * WG), p.c_in.div_ceil(BLOCK), p.batch];
    let views = [padded.view(), blocked.view(), dx.view()];
    Ok([pad, block, gpu.dispatch(Kernel::Conv1dBackwardInput, &p, &views, groups)?])
}

/// `dw = dL/dw`, summed over batch and frames; overwrites, or adds when `accumulate`.
pub fn backward_weight(
    gpu: &Gpu,
    layer: Conv1d,
    x: &Tensor,
    dy: &Tensor,
    grad_weight: View<'_>,
    accumulate: bool,
) -> Result<[Dispatch; 3]> {
    let p = Params::new(layer, x.shape(), accumulate, false)?;
    check_len("conv1d weight gradient", grad_weight, layer.weight_len())?;
    check_shape("conv1d output gradient", dy, x.shape().with_channels(layer.c_out))?;
    let (padded, pad) = pack::frames(gpu, x, p.pad as usize, p.padded as usize)?;
    let s = dy.shape();
    let dims = Dims { batch: s.batch, channels: s.channels, groups: 1, frames: s.frames };
    let (blocked, block) = pack::blocks(gpu, Layout::Blocked, dy.view(), dims, p.frames4 as usize)?;
    let lanes = p.c_in * (p.taps / 4);
    let groups = [lanes.div_ceil(WG), p.c_out.div_ceil(BLOCK), 1];
    let views = [padded.view(), blocked.view(), grad_weight];
    Ok([pad, block, gpu.dispatch(Kernel::Conv1dBackwardWeight, &p, &views, groups)?])
}

/// `db = dL/db`, summed over batch and frames; overwrites, or adds when `accumulate`.
pub fn backward_bias(gpu: &Gpu, layer: Conv1d, dy: &Tensor, grad_bias: View<'_>, accumulate: bool) -> Result<Dispatch> {
    let p = Params::new(layer, dy.shape().with_channels(layer.c_in), accumulate, false)?;
    check_len("conv1d bias gradient", grad_bias, layer.c_out)?;
    if dy.shape().channels != layer.c_out {
        return Err(shape_error("conv1d output gradient", layer.c_out, dy.shape()));
    }
    let groups = [p.c_out.div_ceil(WG), 1, 1];
    gpu.dispatch(Kernel::Conv1dBackwardBias, &p, &[dy.view(), grad_bias], groups)
}
