//! Inverted dropout with a counter-based mask: `shaders/dropout.wgsl`. Reference: [`crate::reference::dropout`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::rng::Seed;
use crate::tensor::Tensor;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub rate: f32,
    pub scale: f32,
    pub _p0: u32,
    pub seed_lo: u32,
    pub seed_hi: u32,
    pub _p1: u32,
    pub _p2: u32,
}

impl Params {
    /// `rate` is the probability of dropping, in [0, 1).
    pub fn new(count: usize, rate: f32, seed: Seed) -> Self {
        Params {
            count: count as u32,
            rate,
            scale: 1.0 / (1.0 - rate),
            _p0: 0,
            seed_lo: seed.lo(),
            seed_hi: seed.hi(),
            _p1: 0,
            _p2: 0,
        }
    }
}

fn check(rate: f32, a: &Tensor, b: &Tensor) -> Result<()> {
    if !(0.0..1.0).contains(&rate) {
        return Err(shape_error("dropout", "a rate in [0, 1)", rate));
    }
    if a.shape() != b.shape() {
        return Err(shape_error("dropout", a.shape(), b.shape()));
    }
    Ok(())
}

/// `y = x * keep / (1 - rate)`. Change the seed per step with [`Dispatch::set_params`].
pub fn forward(gpu: &Gpu, rate: f32, seed: Seed, x: &Tensor, y: &Tensor) -> Result<Dispatch> {
    check(rate, x, y)?;
    let groups = gpu.grid(groups_for(x.len()));
    gpu.dispatch(Kernel::DropoutForward, &Params::new(x.len(), rate, seed), &[x.view(), y.view()], groups)
}

/// `dx = dy * keep / (1 - rate)`, the same mask as the forward with the same seed.
pub fn backward(gpu: &Gpu, rate: f32, seed: Seed, dy: &Tensor, dx: &Tensor) -> Result<Dispatch> {
    check(rate, dy, dx)?;
    let groups = gpu.grid(groups_for(dy.len()));
    gpu.dispatch(Kernel::DropoutBackward, &Params::new(dy.len(), rate, seed), &[dy.view(), dx.view()], groups)
}
