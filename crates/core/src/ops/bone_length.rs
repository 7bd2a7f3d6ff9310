//! Bone lengths, the editing cost of Holden 2016 §7 (spec §1.10): `shaders/bone_length.wgsl`.
//! Reference: [`crate::reference::bone_length`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::ops::reduce::{self, Losses, chunking};
use crate::tensor::{Shape, Tensor};

/// The small constant inside the square root, so a zero-length bone still has a gradient (spec §6).
pub const EPS: f32 = 1e-6;

/// One bone: the x channels of its two joints (y and z follow) and the length it should keep.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct Bone {
    pub child: usize,
    pub parent: usize,
    pub length: f32,
}

/// The storage layout of a bone (`struct Bone` in the WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct BoneData {
    pub child: u32,
    pub parent: u32,
    pub length: f32,
    pub _p0: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub chunk: u32,
    pub bones: u32,
    pub _p0: u32,
    pub scale: f32,
    pub eps: f32,
}

/// The bones on the device, uploaded once.
pub struct Bones {
    data: Tensor,
    count: usize,
    highest: usize,
}

impl Bones {
    pub fn new(gpu: &Gpu, bones: &[Bone]) -> Result<Self> {
        let data: Vec<BoneData> = bones
            .iter()
            .map(|b| BoneData { child: b.child as u32, parent: b.parent as u32, length: b.length, _p0: 0 })
            .collect();
        let floats: &[f32] = bytemuck::cast_slice(&data);
        let tensor = Tensor::from_slice(gpu, Shape::new(1, 1, floats.len().max(4)), &pad(floats))?;
        let highest = bones.iter().map(|b| b.child.max(b.parent) + 2).max().unwrap_or(0);
        Ok(Bones { data: tensor, count: bones.len(), highest })
    }
}

fn pad(floats: &[f32]) -> Vec<f32> {
    let mut v = floats.to_vec();
    v.resize(floats.len().max(4), 0.0);
    v
}

fn params(bones: &Bones, v: Shape, weight: f32) -> Result<Params> {
    if bones.highest >= v.channels {
        return Err(shape_error("bone_length channels", format!("below {}", v.channels), bones.highest));
    }
    Ok(Params {
        batch: v.batch as u32,
        channels: v.channels as u32,
        frames: v.frames as u32,
        chunk: chunking(v.batch * v.frames).0 as u32,
        bones: bones.count as u32,
        _p0: 0,
        scale: weight / (v.batch * bones.count.max(1) * v.frames) as f32,
        eps: EPS,
    })
}

/// `losses[slot] = weight * mean_{n, b, t} (|p_child - p_parent| - length)^2`.
pub fn forward(
    gpu: &Gpu,
    bones: &Bones,
    v: &Tensor,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(bones, v.shape(), weight)?;
    let partials = reduce::partials_for(gpu, v.shape().batch * v.shape().frames)?;
    let groups = gpu.grid(groups_for(partials.len()));
    let partial =
        gpu.dispatch(Kernel::BoneLengthForward, &p, &[v.view(), bones.data.view(), partials.view()], groups)?;
    Ok([partial, reduce::sum(gpu, &partials, 1.0, losses, slot)?])
}

/// `dv += weight * d cost / dv`.
pub fn backward(gpu: &Gpu, bones: &Bones, v: &Tensor, weight: f32, dv: &Tensor) -> Result<Dispatch> {
    let p = params(bones, v.shape(), weight)?;
    if dv.shape() != v.shape() {
        return Err(shape_error("bone_length gradient", v.shape(), dv.shape()));
    }
    let groups = gpu.grid(groups_for(v.shape().batch * v.shape().frames));
    gpu.dispatch(Kernel::BoneLengthBackward, &p, &[v.view(), bones.data.view(), dv.view()], groups)
}
