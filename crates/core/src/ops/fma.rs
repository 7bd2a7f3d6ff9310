//! The FMA-throughput kernel (`shaders/fma.wgsl`): the device's arithmetic ceiling, for benchmarks.

use bytemuck::{Pod, Zeroable};

use crate::error::Result;
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::tensor::Tensor;

/// Independent FMA chains per invocation (six vec4s in the WGSL).
pub const CHAINS: u64 = 24;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub iterations: u32,
    pub _p0: u32,
    pub m: f32,
    pub k: f32,
}

/// One invocation per element of `out`, each running `iterations` rounds of 24 FMAs.
/// Floating-point operations: `out.len() * iterations * 24 * 2`.
pub fn peak(gpu: &Gpu, iterations: u32, out: &Tensor) -> Result<Dispatch> {
    let p = Params { iterations, _p0: 0, m: 0.999_99, k: 1e-6 };
    let groups = gpu.grid(groups_for(out.len()));
    gpu.dispatch(Kernel::FmaPeak, &p, &[out.view()], groups)
}

/// What one invocation ends with, for validating the kernel: the sum of its 24 chains.
pub fn reference(index: u32, iterations: u32) -> f32 {
    let s = index as f32 * 1e-6;
    let mut total = 0.0f32;
    for j in 0..CHAINS {
        let mut a = s + j as f32;
        for _ in 0..iterations {
            a = a.mul_add(0.999_99, 1e-6);
        }
        total += a;
    }
    total
}
