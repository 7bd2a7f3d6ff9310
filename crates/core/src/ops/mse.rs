//! Mean squared error and its gradient: `shaders/mse.wgsl`. Reference: [`crate::reference::mse`].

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
    pub count: u32,
    pub chunk: u32,
    pub scale: f32,
    pub _p0: u32,
}

fn params(prediction: &Tensor, target: &Tensor, weight: f32) -> Result<Params> {
    if prediction.shape() != target.shape() {
        return Err(shape_error("mse", prediction.shape(), target.shape()));
    }
    let count = prediction.len();
    Ok(Params { count: count as u32, chunk: chunking(count).0 as u32, scale: weight / count as f32, _p0: 0 })
}

/// `losses[slot] = weight * mean((prediction - target)^2)`: partial sums, then the ordered reduce.
pub fn forward(
    gpu: &Gpu,
    prediction: &Tensor,
    target: &Tensor,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(prediction, target, weight)?;
    let partials = reduce::partials_for(gpu, prediction.len())?;
    let groups = gpu.grid(groups_for(partials.len()));
    let partial = gpu.dispatch(Kernel::MseForward, &p, &[prediction.view(), target.view(), partials.view()], groups)?;
    Ok([partial, reduce::sum(gpu, &partials, p.scale, losses, slot)?])
}

/// `grad = weight * 2 (prediction - target) / count`, overwriting grad.
pub fn backward(gpu: &Gpu, prediction: &Tensor, target: &Tensor, weight: f32, grad: &Tensor) -> Result<Dispatch> {
    let p = params(prediction, target, weight)?;
    if grad.shape() != prediction.shape() {
        return Err(shape_error("mse gradient", prediction.shape(), grad.shape()));
    }
    let groups = gpu.grid(groups_for(prediction.len()));
    gpu.dispatch(Kernel::MseBackward, &p, &[prediction.view(), target.view(), grad.view()], groups)
}
