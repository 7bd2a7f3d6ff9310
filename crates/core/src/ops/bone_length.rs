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
    pub matching: u32,
    pub stride: u32,
    pub _p0: u32,
    pub scale: f32,
    pub eps: f32,
    pub _p1: f32,
    pub _p2: f32,
}

/// The bones on the device, uploaded once, with the per-channel map `p = v · gain + offset` their
/// joints' positions are read through.
pub struct Bones {
    data: Tensor,
    affine: Tensor,
    stride: usize,
    count: usize,
    highest: usize,
}

impl Bones {
    /// Bones of motion whose channels are positions as they stand (the editor's).
    pub fn new(gpu: &Gpu, bones: &[Bone]) -> Result<Self> {
        let channels = bones.iter().map(|b| b.child.max(b.parent) + 3).max().unwrap_or(0);
        Bones::mapped(gpu, bones, &vec![1.0; channels], &vec![0.0; channels])
    }

    /// Bones of normalised motion: channel `c`'s position is `v · gain[c] + offset[c]` (a dataset's
    /// std and mean), so lengths are measured in the body's own units.
    pub fn mapped(gpu: &Gpu, bones: &[Bone], gain: &[f32], offset: &[f32]) -> Result<Self> {
        let highest = bones.iter().map(|b| b.child.max(b.parent) + 2).max().unwrap_or(0);
        if gain.len() != offset.len() || gain.len() <= highest && !bones.is_empty() {
            let wanted = format!("{} gains and offsets alike", highest + 1);
            return Err(shape_error("bone_length map", wanted, format!("{} and {}", gain.len(), offset.len())));
        }
        let data: Vec<BoneData> = bones
            .iter()
            .map(|b| BoneData { child: b.child as u32, parent: b.parent as u32, length: b.length, _p0: 0 })
            .collect();
        let floats: &[f32] = bytemuck::cast_slice(&data);
        let tensor = Tensor::from_slice(gpu, Shape::new(1, 1, floats.len().max(4)), &pad(floats))?;
        let map = [gain, offset].concat();
        let affine = Tensor::from_slice(gpu, Shape::new(1, 1, map.len().max(4)), &pad(&map))?;
        Ok(Bones { data: tensor, affine, stride: gain.len(), count: bones.len(), highest })
    }
}

fn pad(floats: &[f32]) -> Vec<f32> {
    let mut v = floats.to_vec();
    v.resize(floats.len().max(4), 0.0);
    v
}

fn params(bones: &Bones, v: Shape, weight: f32, matching: bool) -> Result<Params> {
    if bones.highest >= v.channels {
        return Err(shape_error("bone_length channels", format!("below {}", v.channels), bones.highest));
    }
    Ok(Params {
        batch: v.batch as u32,
        channels: v.channels as u32,
        frames: v.frames as u32,
        chunk: chunking(v.batch * v.frames).0 as u32,
        bones: bones.count as u32,
        matching: u32::from(matching),
        stride: bones.stride as u32,
        _p0: 0,
        scale: weight / (v.batch * bones.count.max(1) * v.frames) as f32,
        eps: EPS,
        _p1: 0.0,
        _p2: 0.0,
    })
}

/// Where each bone's target length comes from.
#[derive(Clone, Copy)]
pub enum Target<'a> {
    /// The length in [`Bone::length`].
    Fixed,
    /// The same bone's length in this motion (of `v`'s shape, read through the same map) at the
    /// same frame: a training target's own body.
    Matching(&'a Tensor),
}

impl<'a> Target<'a> {
    fn tensor(self, v: &'a Tensor) -> Result<&'a Tensor> {
        match self {
            Target::Fixed => Ok(v),
            Target::Matching(r) if r.shape() == v.shape() => Ok(r),
            Target::Matching(r) => Err(shape_error("bone_length reference", v.shape(), r.shape())),
        }
    }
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
    forward_to(gpu, bones, v, Target::Fixed, weight, losses, slot)
}

/// [`forward`] with the target lengths of `target`.
pub fn forward_to(
    gpu: &Gpu,
    bones: &Bones,
    v: &Tensor,
    target: Target<'_>,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(bones, v.shape(), weight, matches!(target, Target::Matching(_)))?;
    let r = target.tensor(v)?;
    let partials = reduce::partials_for(gpu, v.shape().batch * v.shape().frames)?;
    let groups = gpu.grid(groups_for(partials.len()));
    let views = [v.view(), bones.data.view(), partials.view(), r.view(), bones.affine.view()];
    let partial = gpu.dispatch(Kernel::BoneLengthForward, &p, &views, groups)?;
    Ok([partial, reduce::sum(gpu, &partials, 1.0, losses, slot)?])
}

/// `dv += weight * d cost / dv`.
pub fn backward(gpu: &Gpu, bones: &Bones, v: &Tensor, weight: f32, dv: &Tensor) -> Result<Dispatch> {
    backward_to(gpu, bones, v, Target::Fixed, weight, dv)
}

/// [`backward`] with the target lengths of `target`; no gradient flows to the target.
pub fn backward_to(
    gpu: &Gpu,
    bones: &Bones,
    v: &Tensor,
    target: Target<'_>,
    weight: f32,
    dv: &Tensor,
) -> Result<Dispatch> {
    let p = params(bones, v.shape(), weight, matches!(target, Target::Matching(_)))?;
    if dv.shape() != v.shape() {
        return Err(shape_error("bone_length gradient", v.shape(), dv.shape()));
    }
    let r = target.tensor(v)?;
    let groups = gpu.grid(groups_for(v.shape().batch * v.shape().frames));
    let views = [v.view(), bones.data.view(), dv.view(), r.view(), bones.affine.view()];
    gpu.dispatch(Kernel::BoneLengthBackward, &p, &views, groups)
}
