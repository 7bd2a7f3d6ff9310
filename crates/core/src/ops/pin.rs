//! Positional constraints: joints held at targets over frame ranges, in the root's frame or in world
//! space (Holden 2016 §7.2): `shaders/pin.wgsl`. Reference: [`crate::reference::pin`].

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::ops::groups_for;
use crate::ops::reduce::{self, Losses, chunking};
use crate::tensor::{Shape, Tensor};

/// Where a pin's target lives.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Space {
    /// The character's root frame, relative to another joint's x channel (or to the root itself).
    Local { relative: Option<usize> },
    /// World space, through the root's integrated path ([`crate::ops::root_path`]).
    World,
}

/// Joint `channel` (its x channel; y and z follow) held at `target` over frames `first..=last`.
/// The cost is `weight * mean over the range of |q - target|^2`.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct Pin {
    pub channel: usize,
    pub space: Space,
    pub first: usize,
    pub last: usize,
    pub target: [f32; 3],
    pub weight: f32,
}

const NONE: u32 = u32::MAX;

/// The storage layout of a pin (`struct Pin` in the WGSL); the weight already divided by the range.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct PinData {
    pub channel: u32,
    pub relative: u32,
    pub first: u32,
    pub last: u32,
    pub target: [f32; 3],
    pub weight: f32,
    pub world: u32,
    pub _p0: [u32; 3],
}

impl Pin {
    pub fn data(&self) -> PinData {
        let (relative, world) = match self.space {
            Space::Local { relative } => (relative.map_or(NONE, |r| r as u32), 0),
            Space::World => (NONE, 1),
        };
        let frames = (self.last + 1).saturating_sub(self.first).max(1);
        PinData {
            channel: self.channel as u32,
            relative,
            first: self.first as u32,
            last: self.last as u32,
            target: self.target,
            weight: self.weight / frames as f32,
            world,
            _p0: [0; 3],
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub chunk: u32,
    pub pins: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

/// The pins on the device, uploaded once.
pub struct Pins {
    data: Tensor,
    count: usize,
    highest: usize,
    world: bool,
}

impl Pins {
    pub fn new(gpu: &Gpu, pins: &[Pin]) -> Result<Self> {
        let data: Vec<PinData> = pins.iter().map(Pin::data).collect();
        let mut floats: Vec<f32> = bytemuck::cast_slice(&data).to_vec();
        floats.resize(floats.len().max(12), 0.0);
        let tensor = Tensor::from_slice(gpu, Shape::new(1, 1, floats.len()), &floats)?;
        let highest = pins
            .iter()
            .map(|p| match p.space {
                Space::Local { relative: Some(r) } => p.channel.max(r) + 2,
                _ => p.channel + 2,
            })
            .max()
            .unwrap_or(0);
        let world = pins.iter().any(|p| p.space == Space::World);
        Ok(Pins { data: tensor, count: pins.len(), highest, world })
    }

    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Whether any pin is in world space, and so needs the root's path.
    pub fn world(&self) -> bool {
        self.world
    }
}

fn params(pins: &Pins, v: Shape, path: &Tensor) -> Result<Params> {
    if pins.highest >= v.channels {
        return Err(shape_error("pin channels", format!("below {}", v.channels), pins.highest));
    }
    let expected = v.with_channels(3);
    if path.shape() != expected {
        return Err(shape_error("pin path", expected, path.shape()));
    }
    Ok(Params {
        batch: v.batch as u32,
        channels: v.channels as u32,
        frames: v.frames as u32,
        chunk: chunking(v.batch * v.frames).0 as u32,
        pins: pins.count as u32,
        _p0: 0,
        _p1: 0,
        _p2: 0,
    })
}

/// `losses[slot] = sum over pins of weight * mean over its range of |q - target|^2`. `path`
/// `(batch, 3, frames)` is the root's path from [`crate::ops::root_path::forward`] (any tensor of
/// that shape when no pin is in world space).
pub fn forward(
    gpu: &Gpu,
    pins: &Pins,
    v: &Tensor,
    path: &Tensor,
    losses: &Losses,
    slot: usize,
) -> Result<[Dispatch; 2]> {
    let p = params(pins, v.shape(), path)?;
    let partials = reduce::partials_for(gpu, v.shape().batch * v.shape().frames)?;
    let groups = gpu.grid(groups_for(partials.len()));
    let views = [v.view(), pins.data.view(), path.view(), partials.view()];
    let partial = gpu.dispatch(Kernel::PinForward, &p, &views, groups)?;
    Ok([partial, reduce::sum(gpu, &partials, 1.0, losses, slot)?])
}

/// `dv += d cost / dv` for root-local pins and the direct part of world pins; `dpath` (overwritten)
/// gets `d cost / d(θ, tx, tz)` per frame, which [`crate::ops::root_path::backward`] carries on.
pub fn backward(gpu: &Gpu, pins: &Pins, v: &Tensor, path: &Tensor, dv: &Tensor, dpath: &Tensor) -> Result<Dispatch> {
    let p = params(pins, v.shape(), path)?;
    if dv.shape() != v.shape() || dpath.shape() != path.shape() {
        return Err(shape_error("pin gradient", (v.shape(), path.shape()), (dv.shape(), dpath.shape())));
    }
    let groups = gpu.grid(groups_for(v.shape().batch * v.shape().frames));
    let views = [v.view(), pins.data.view(), path.view(), dv.view(), dpath.view()];
    gpu.dispatch(Kernel::PinBackward, &p, &views, groups)
}
