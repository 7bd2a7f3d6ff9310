//! Depool x2 over frames, random or spread: `shaders/depool.wgsl`. Reference: [`crate::reference::depool`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::rng::Seed;
use crate::tensor::Tensor;

/// How a hidden value fills its two frames.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Depool {
    /// `x/2` in both slots: the expectation, for deterministic inference.
    Spread,
    /// One slot, chosen by the seeded RNG, keeps `x`; the other is 0 (training, spec §1.5).
    Random(Seed),
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub pairs: u32,
    pub mode: u32,
    pub seed_lo: u32,
    pub seed_hi: u32,
}

impl Params {
    pub fn new(pairs: usize, mode: Depool) -> Self {
        let (mode, seed) = match mode {
            Depool::Spread => (0, Seed(0)),
            Depool::Random(seed) => (1, seed),
        };
        Params { pairs: pairs as u32, mode, seed_lo: seed.lo(), seed_hi: seed.hi() }
    }
}

fn check(small: &Tensor, large: &Tensor) -> Result<()> {
    let expected = small.shape().with_frames(small.shape().frames * 2);
    if large.shape() != expected {
        return Err(shape_error("depool", expected, large.shape()));
    }
    Ok(())
}

/// x `(batch, channels, frames)` to y `(batch, channels, 2*frames)`.
pub fn forward(gpu: &Gpu, mode: Depool, x: &Tensor, y: &Tensor) -> Result<Dispatch> {
    check(x, y)?;
    let p = Params::new(x.len(), mode);
    gpu.dispatch(Kernel::DepoolForward, &p, &[x.view(), y.view()], gpu.grid(groups_for(x.len())))
}

/// dy `(batch, channels, 2*frames)` to dx `(batch, channels, frames)`; `mode` must match the forward.
pub fn backward(gpu: &Gpu, mode: Depool, dy: &Tensor, dx: &Tensor) -> Result<Dispatch> {
    check(dx, dy)?;
    let p = Params::new(dx.len(), mode);
    gpu.dispatch(Kernel::DepoolBackward, &p, &[dy.view(), dx.view()], gpu.grid(groups_for(dx.len())))
}
