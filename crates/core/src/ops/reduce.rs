//! Deterministic sums: ordered partial sums per chunk (in each loss's forward entry point), then one
//! ordered pass into a loss slot (`shaders/reduce.wgsl`). No float atomics anywhere.

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu, View};
use crate::kernels::Kernel;
use crate::tensor::{Shape, Tensor};

/// Most partial sums one reduction writes.
const MAX_PARTIALS: usize = 4096;
/// Fewest elements per partial sum.
const MIN_CHUNK: usize = 256;

/// (elements per partial, number of partials) for `count` elements.
pub fn chunking(count: usize) -> (usize, usize) {
    let chunk = count.div_ceil(MAX_PARTIALS).max(MIN_CHUNK);
    (chunk, count.div_ceil(chunk).max(1))
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub count: u32,
    pub slot: u32,
    pub scale: f32,
    pub _p0: u32,
}

/// Scalar results (loss terms) on the device, one slot each; read back only when asked.
pub struct Losses {
    values: Tensor,
}

impl Losses {
    pub fn new(gpu: &Gpu, slots: usize) -> Result<Self> {
        Ok(Losses { values: Tensor::zeros(gpu, Shape::new(1, slots, 1))? })
    }

    pub fn slots(&self) -> usize {
        self.values.len()
    }

    pub fn view(&self) -> View<'_> {
        self.values.view()
    }

    /// Waits for the GPU and reads every slot.
    pub fn read(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        self.values.download(gpu)
    }
}

/// `losses[slot] = scale * sum(partials)`.
pub fn sum(gpu: &Gpu, partials: &Tensor, scale: f32, losses: &Losses, slot: usize) -> Result<Dispatch> {
    if slot >= losses.slots() {
        return Err(shape_error("reduce", format!("a slot below {}", losses.slots()), slot));
    }
    let p = Params { count: partials.len() as u32, slot: slot as u32, scale, _p0: 0 };
    gpu.dispatch(Kernel::ReduceSum, &p, &[partials.view(), losses.view()], [1, 1, 1])
}

/// A partials buffer sized for `count` elements.
pub fn partials_for(gpu: &Gpu, count: usize) -> Result<Tensor> {
    Tensor::zeros(gpu, Shape::new(1, chunking(count).1, 1))
}
