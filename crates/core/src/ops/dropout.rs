//! Inverted dropout with a counter-based mask: `shaders/dropout.wgsl`. Reference: [`crate::reference::dropout`].

use std::ops::Range;

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::rng::Seed;
use crate::tensor::{Shape, Tensor};

/// A dropout layer: each value is dropped with probability `rate` and the rest scaled by
/// 1/(1 − rate), except in the channels `spared`, which pass unchanged in training as at inference.
#[derive(Clone, PartialEq, Debug)]
pub struct Dropout {
    pub rate: f32,
    pub spared: Range<usize>,
}

impl Dropout {
    /// Every channel dropped alike, as the original's layers do.
    pub const fn new(rate: f32) -> Self {
        Dropout { rate, spared: 0..0 }
    }

    /// The same, with the channels `spared` never dropped.
    pub fn sparing(self, spared: Range<usize>) -> Self {
        Dropout { spared, ..self }
    }

    /// The factor on element `index` of a `(…, channels, frames)` tensor: 1 in a spared channel,
    /// else 0 or 1/(1 − rate) as `uniform` (the element's draw, in [0, 1)) falls.
    pub fn factor(&self, index: usize, channels: usize, frames: usize, uniform: impl FnOnce() -> f32) -> f32 {
        if self.spared.contains(&(index / frames % channels)) {
            1.0
        } else if uniform() >= self.rate {
            1.0 / (1.0 - self.rate)
        } else {
            0.0
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub rate: f32,
    pub scale: f32,
    pub frames: u32,
    pub seed_lo: u32,
    pub seed_hi: u32,
    pub channels: u32,
    pub spared_from: u32,
    pub spared_to: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

impl Params {
    /// For a tensor of `shape`; `dropout.rate` is the probability of dropping, in [0, 1).
    pub fn new(shape: Shape, dropout: &Dropout, seed: Seed) -> Self {
        Params {
            count: shape.len() as u32,
            rate: dropout.rate,
            scale: 1.0 / (1.0 - dropout.rate),
            frames: shape.frames.max(1) as u32,
            seed_lo: seed.lo(),
            seed_hi: seed.hi(),
            channels: shape.channels.max(1) as u32,
            spared_from: dropout.spared.start as u32,
            spared_to: dropout.spared.end as u32,
            _p0: 0,
            _p1: 0,
            _p2: 0,
        }
    }
}

fn check(dropout: &Dropout, a: &Tensor, b: &Tensor) -> Result<()> {
    if !(0.0..1.0).contains(&dropout.rate) {
        return Err(shape_error("dropout", "a rate in [0, 1)", dropout.rate));
    }
    if a.shape() != b.shape() {
        return Err(shape_error("dropout", a.shape(), b.shape()));
    }
    if dropout.spared.end > a.shape().channels {
        let channels = a.shape().channels;
        return Err(shape_error("dropout", format_args!("spared channels within the {channels}"), &dropout.spared));
    }
    Ok(())
}

/// `y = x * keep / (1 - rate)`, and `y = x` in the spared channels. Change the seed per step with
/// [`Dispatch::set_params`].
pub fn forward(gpu: &Gpu, dropout: &Dropout, seed: Seed, x: &Tensor, y: &Tensor) -> Result<Dispatch> {
    check(dropout, x, y)?;
    let groups = gpu.grid(groups_for(x.len()));
    let params = Params::new(x.shape(), dropout, seed);
    gpu.dispatch(Kernel::DropoutForward, &params, &[x.view(), y.view()], groups)
}

/// `dx = dy * keep / (1 - rate)`, the same mask as the forward with the same seed.
pub fn backward(gpu: &Gpu, dropout: &Dropout, seed: Seed, dy: &Tensor, dx: &Tensor) -> Result<Dispatch> {
    check(dropout, dy, dx)?;
    let groups = gpu.grid(groups_for(dy.len()));
    let params = Params::new(dy.shape(), dropout, seed);
    gpu.dispatch(Kernel::DropoutBackward, &params, &[dy.view(), dx.view()], groups)
}
