//! L1 penalties: `shaders/l1.wgsl`. Reference: [`crate::reference::l1`].
//!
//! The same kernel serves the original's weight penalty (spec §1.6: `0.01 * mean|W|` per layer,
//! averaged over the network's nested layer lists, e.g. `0.001 * mean|W_enc|` for the CAE encoder;
//! see [`weight_scale`]) and the 2015 activation penalty `alpha * ||Phi(X)||_1`.

use bytemuck::{Pod, Zeroable};

use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::ops::reduce::{self, Losses, chunking};
use crate::tensor::Shape;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub chunk: u32,
    pub scale: f32,
    pub _p0: u32,
}

/// The per-element scale of the original's weight penalty `gamma * mean|W| / layers`:
/// `gamma / (layers * len)`.
pub fn weight_scale(gamma: f32, layers: f32, len: usize) -> f32 {
    gamma / (layers * len as f32)
}

fn params(count: usize, scale: f32) -> Params {
    Params { count: count as u32, chunk: chunking(count).0 as u32, scale, _p0: 0 }
}

/// `losses[slot] = scale * sum|x|`.
pub fn forward(gpu: &Gpu, x: View<'_>, scale: f32, losses: &Losses, slot: usize) -> Result<[Dispatch; 2]> {
    let count = (x.size / 4) as usize;
    let partials = reduce::partials_for(gpu, count)?;
    let p = params(count, scale);
    let groups = gpu.grid(groups_for(partials.len()));
    let partial = gpu.dispatch(Kernel::L1Forward, &p, &[x, partials.view()], groups)?;
    Ok([partial, reduce::sum(gpu, &partials, scale, losses, slot)?])
}

/// `grad += scale * sign(x)`; grad covers the same elements as x.
pub fn backward(gpu: &Gpu, x: View<'_>, scale: f32, grad: View<'_>) -> Result<Dispatch> {
    let count = (x.size / 4) as usize;
    if grad.size != x.size {
        return Err(crate::error::shape_error("l1 gradient", Shape::new(1, 1, count), grad.size / 4));
    }
    let groups = gpu.grid(groups_for(count));
    gpu.dispatch(Kernel::L1Backward, &params(count, scale), &[x, grad], groups)
}
