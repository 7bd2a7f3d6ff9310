//! ReLU, tanh and atanh with their derivatives: `shaders/activation.wgsl`. Reference: [`crate::reference::activation`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::tensor::Tensor;

/// The element-wise non-linearity; the discriminant is the WGSL `kind`.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Activation {
    Relu = 0,
    Tanh = 1,
    /// The 2015 model's inverse projection, of the input clamped to ±[`ATANH_LIMIT`] (gradient 0
    /// beyond), so an unbounded reconstruction fed to it stays finite.
    Atanh = 2,
}

/// Where atanh's input is clamped: atanh(0.999) = 3.8.
pub const ATANH_LIMIT: f32 = 0.999;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub kind: u32,
    pub _p0: u32,
    pub _p1: u32,
}

fn same(op: &'static str, a: &Tensor, b: &Tensor) -> Result<()> {
    if a.shape() != b.shape() {
        return Err(shape_error(op, a.shape(), b.shape()));
    }
    Ok(())
}

fn params(kind: Activation, count: usize) -> Params {
    Params { count: count as u32, kind: kind as u32, _p0: 0, _p1: 0 }
}

/// `y = f(x)`.
pub fn forward(gpu: &Gpu, kind: Activation, x: &Tensor, y: &Tensor) -> Result<Dispatch> {
    same("activation", x, y)?;
    let groups = gpu.grid(groups_for(x.len()));
    gpu.dispatch(Kernel::ActivationForward, &params(kind, x.len()), &[x.view(), y.view()], groups)
}

/// `dx = dy * f'(x)`, with x the forward input.
pub fn backward(gpu: &Gpu, kind: Activation, x: &Tensor, dy: &Tensor, dx: &Tensor) -> Result<Dispatch> {
    same("activation gradient", x, dy)?;
    same("activation gradient", x, dx)?;
    let groups = gpu.grid(groups_for(x.len()));
    gpu.dispatch(Kernel::ActivationBackward, &params(kind, x.len()), &[x.view(), dy.view(), dx.view()], groups)
}
