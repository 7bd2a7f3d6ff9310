//! Foot sliding, the editing cost of Holden 2016 §7 (spec §1.10): `shaders/foot_sliding.wgsl`.
//! Reference: [`crate::reference::foot_sliding`]. The engine knows no skeleton: [`Feet`] names the
//! channels.

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::ops::reduce::{self, Losses, chunking};
use crate::ops::root_path::Root;
use crate::tensor::{Shape, Tensor};

/// Where the feet and the root's motion are in a frame's channels.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Feet {
    /// The x channel of each foot joint (y and z follow), in contact-channel order.
    pub feet: [usize; 4],
    pub root: Root,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub chunk: u32,
    pub vx: u32,
    pub vz: u32,
    pub yaw: u32,
    pub _p0: u32,
    pub feet: [u32; 4],
    pub k_step: f32,
    pub k_floor: f32,
    pub _p1: u32,
    pub _p2: u32,
}

/// The scales that make `weight` times the original's cost: the mean of four terms, each 10 × a mean.
pub fn scales(weight: f32, batch: usize, frames: usize) -> (f32, f32) {
    let per = 4.0 * batch as f32 * 4.0;
    (weight * 10.0 / (per * (frames.max(2) - 1) as f32), weight * 10.0 / (per * frames as f32))
}

fn params(feet: Feet, v: Shape, contacts: &Tensor, weight: f32) -> Result<Params> {
    let expected = v.with_channels(4);
    if contacts.shape() != expected {
        return Err(shape_error("foot_sliding contacts", expected, contacts.shape()));
    }
    let Root { vx, vz, yaw } = feet.root;
    let highest = feet.feet.iter().map(|f| f + 2).chain([vx, vz, yaw]).max().unwrap_or(0);
    if highest >= v.channels {
        return Err(shape_error("foot_sliding channels", format!("below {}", v.channels), highest));
    }
    let (k_step, k_floor) = scales(weight, v.batch, v.frames);
    Ok(Params {
        batch: v.batch as u32,
        channels: v.channels as u32,
        frames: v.frames as u32,
        chunk: chunking(v.batch * v.frames).0 as u32,
        vx: vx as u32,
        vz: vz as u32,
        yaw: yaw as u32,
        _p0: 0,
        feet: feet.feet.map(|f| f as u32),
        k_step,
        k_floor,
        _p1: 0,
        _p2: 0,
    })
}

/// `losses[slot] = weight * cost(v)`; v `(batch, channels, frames)`, contacts `(batch, 4, frames)`.
pub fn forward(
    gpu: &Gpu,
    feet: Feet,
    v: &Tensor,
    contacts: &Tensor,
    weight: f32,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(feet, v.shape(), contacts, weight)?;
    let items = v.shape().batch * v.shape().frames;
    let partials = reduce::partials_for(gpu, items)?;
    let groups = gpu.grid(groups_for(partials.len()));
    let partial =
        gpu.dispatch(Kernel::FootSlidingForward, &p, &[v.view(), contacts.view(), partials.view()], groups)?;
    Ok([partial, reduce::sum(gpu, &partials, 1.0, losses, slot)?])
}

/// `dv += weight * d cost / dv`.
pub fn backward(gpu: &Gpu, feet: Feet, v: &Tensor, contacts: &Tensor, weight: f32, dv: &Tensor) -> Result<Dispatch> {
    let p = params(feet, v.shape(), contacts, weight)?;
    if dv.shape() != v.shape() {
        return Err(shape_error("foot_sliding gradient", v.shape(), dv.shape()));
    }
    let groups = gpu.grid(groups_for(v.shape().batch * v.shape().frames));
    gpu.dispatch(Kernel::FootSlidingBackward, &p, &[v.view(), contacts.view(), dv.view()], groups)
}
