//! Adam over the whole parameter store in one dispatch: `shaders/adam.wgsl`. Reference: [`crate::reference::adam`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::params::{ParamStore, Part};

/// Adam's settings. Defaults are the original training's (spec §1.7).
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct Adam {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
}

impl Default for Adam {
    fn default() -> Self {
        Adam { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub correction1: f32,
    pub correction2: f32,
    pub _p3: u32,
    pub _p4: u32,
}

impl Adam {
    /// Params for step `t`, counting from 1; the bias corrections `1 - beta^t` are computed in f64.
    pub fn params(&self, count: usize, t: u64) -> Params {
        let t = t.max(1) as i32;
        Params {
            count: count as u32,
            _p0: 0,
            _p1: 0,
            _p2: 0,
            lr: self.lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            correction1: (1.0 - f64::from(self.beta1).powi(t)) as f32,
            correction2: (1.0 - f64::from(self.beta2).powi(t)) as f32,
            _p3: 0,
            _p4: 0,
        }
    }
}

/// One Adam step over every parameter in `store`, for step `t` (from 1). Advance `t` with
/// [`Dispatch::set_params`] and [`Adam::params`].
pub fn step(gpu: &Gpu, adam: Adam, store: &ParamStore, t: u64) -> Result<Dispatch> {
    let parts = [Part::Value, Part::Grad, Part::FirstMoment, Part::SecondMoment].map(|part| store.all(part));
    step_views(gpu, adam, parts, t)
}

/// One Adam step over buffers of the same length outside a parameter store: `[value, grad, m, v]`
/// (the editor's hidden units).
pub fn step_views(gpu: &Gpu, adam: Adam, views: [View<'_>; 4], t: u64) -> Result<Dispatch> {
    let count = (views[0].size / 4) as usize;
    if let Some(other) = views.iter().find(|v| v.size != views[0].size) {
        return Err(shape_error("adam buffers", count, other.size / 4));
    }
    let p = adam.params(count, t);
    let groups = gpu.grid(groups_for(count));
    gpu.dispatch(Kernel::AdamStep, &p, &views, groups)
}
