//! Conv1d with zero "same" padding: `shaders/conv1d.wgsl`. Reference: [`crate::reference::conv1d`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::pack::{self, Layout};
use crate::tensor::{Shape, Tensor};

/// Channels an invocation owns (`BLOCK` in the WGSL).
const BLOCK: u32 = pack::BLOCK as u32;
const WG: u32 = 64;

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
    pub _padding: u32,
}

impl Params {
    /// Checks `x` against the layer and builds the params.
    pub fn new(layer: Conv1d, x: Shape, accumulate: bool) -> Result<Self> {
        if layer.width % 2 == 0 {
            return Err(shape_error("conv1d", "an odd kernel width", layer.width));
        }
        if x.channels != layer.c_in {
            return Err(shape_error("conv1d", format!("{} input channels", layer.c_in), x));
        }
        Ok(Params {
            batch: x.batch as u32,
            c_in: layer.c_in as u32,
            c_out: layer.c_out as u32,
            frames: x.frames as u32,
            width: layer.width as u32,
            pad: (layer.width / 2) as u32,
            accumulate: u32::from(accumulate),
            _padding: 0,
        })
    }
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
/// Two dispatches: blocking the weights, then the convolution.
pub fn forward(
    gpu: &Gpu,
    layer: Conv1d,
    x: &Tensor,
    weight: View<'_>,
    bias: View<'_>,
    y: &Tensor,
) -> Result<[Dispatch; 2]> {
    let params = Params::new(layer, x.shape(), false)?;
    check_len("conv1d weight", weight, layer.weight_len())?;
    check_len("conv1d bias", bias, layer.c_out)?;
    check_shape("conv1d output", y, x.shape().with_channels(layer.c_out))?;
    let groups = [params.frames.div_ceil(4 * WG), params.c_out.div_ceil(BLOCK), params.batch];
    let rows = Shape::new(1, layer.c_out, layer.c_in * layer.width);
    let (packed, pack) = pack::blocks(gpu, Layout::Blocked, weight, rows)?;
    let views = [x.view(), packed.view(), bias, y.view()];
    let conv = gpu.dispatch(Kernel::Conv1dForward, &params, &views, groups)?;
    Ok([pack, conv])
}

/// `dx = dL/dx` from `dy`; dy `(batch, c_out, frames)`, dx `(batch, c_in, frames)`. Overwrites dx.
/// Two dispatches: the weights transposed and time-reversed, then the correlation.
pub fn backward_input(gpu: &Gpu, layer: Conv1d, dy: &Tensor, weight: View<'_>, dx: &Tensor) -> Result<[Dispatch; 2]> {
    let params = Params::new(layer, dx.shape(), false)?;
    check_len("conv1d weight", weight, layer.weight_len())?;
    check_shape("conv1d output gradient", dy, dx.shape().with_channels(layer.c_out))?;
    let groups = [params.frames.div_ceil(4 * WG), params.c_in.div_ceil(BLOCK), params.batch];
    let kernel = Shape::new(layer.c_out, layer.c_in, layer.width);
    let (packed, pack) = pack::blocks(gpu, Layout::TransposedReversed, weight, kernel)?;
    let views = [dy.view(), packed.view(), dx.view()];
    let conv = gpu.dispatch(Kernel::Conv1dBackwardInput, &params, &views, groups)?;
    Ok([pack, conv])
}

/// `dw = dL/dw`, summed over batch and frames; overwrites, or adds when `accumulate`.
/// Two dispatches: blocking dy, then the correlation.
pub fn backward_weight(
    gpu: &Gpu,
    layer: Conv1d,
    x: &Tensor,
    dy: &Tensor,
    grad_weight: View<'_>,
    accumulate: bool,
) -> Result<[Dispatch; 2]> {
    let params = Params::new(layer, x.shape(), accumulate)?;
    check_len("conv1d weight gradient", grad_weight, layer.weight_len())?;
    check_shape("conv1d output gradient", dy, x.shape().with_channels(layer.c_out))?;
    let lanes = params.c_in * params.width.div_ceil(4);
    let groups = [lanes.div_ceil(WG), params.c_out.div_ceil(BLOCK), 1];
    let (packed, pack) = pack::blocks(gpu, Layout::Blocked, dy.view(), dy.shape())?;
    let views = [x.view(), packed.view(), grad_weight];
    let conv = gpu.dispatch(Kernel::Conv1dBackwardWeight, &params, &views, groups)?;
    Ok([pack, conv])
}

/// `db = dL/db`, summed over batch and frames; overwrites, or adds when `accumulate`.
pub fn backward_bias(gpu: &Gpu, layer: Conv1d, dy: &Tensor, grad_bias: View<'_>, accumulate: bool) -> Result<Dispatch> {
    let params = Params::new(layer, dy.shape().with_channels(layer.c_in), accumulate)?;
    check_len("conv1d bias gradient", grad_bias, layer.c_out)?;
    if dy.shape().channels != layer.c_out {
        return Err(shape_error("conv1d output gradient", layer.c_out, dy.shape()));
    }
    let groups = [params.c_out.div_ceil(WG), 1, 1];
    gpu.dispatch(Kernel::Conv1dBackwardBias, &params, &[dy.view(), grad_bias], groups)
}
