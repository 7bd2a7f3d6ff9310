//! The root's world path integrated from its per-frame velocities, and the way back to them:
//! `shaders/root_path.wgsl`. Reference: [`crate::reference::root_path`]. A chunked scan in one
//! workgroup per batch item; no float atomics.

use bytemuck::{Pod, Zeroable};

use crate::error::{Result, shape_error};
use crate::gpu::{Dispatch, Gpu};
use crate::kernels::Kernel;
use crate::tensor::{Shape, Tensor};

/// The channels of the root's motion: velocity x and z in the root frame, yaw velocity.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Root {
    pub vx: usize,
    pub vz: usize,
    pub yaw: usize,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Params {
    pub batch: u32,
    pub channels: u32,
    pub frames: u32,
    pub vx: u32,
    pub vz: u32,
    pub yaw: u32,
    pub _p0: u32,
    pub _p1: u32,
}

fn params(root: Root, v: Shape, path: &Tensor) -> Result<Params> {
    let expected = v.with_channels(3);
    if path.shape() != expected {
        return Err(shape_error("root_path", expected, path.shape()));
    }
    let highest = root.vx.max(root.vz).max(root.yaw);
    if highest >= v.channels {
        return Err(shape_error("root_path channels", format!("below {}", v.channels), highest));
    }
    Ok(Params {
        batch: v.batch as u32,
        channels: v.channels as u32,
        frames: v.frames as u32,
        vx: root.vx as u32,
        vz: root.vz as u32,
        yaw: root.yaw as u32,
        _p0: 0,
        _p1: 0,
    })
}

/// path `(batch, 3, frames)`: heading θ and translation (tx, tz) of every frame.
pub fn forward(gpu: &Gpu, root: Root, v: &Tensor, path: &Tensor) -> Result<Dispatch> {
    let p = params(root, v.shape(), path)?;
    gpu.dispatch(Kernel::RootPathForward, &p, &[v.view(), path.view()], [p.batch, 1, 1])
}

/// `dv += d/dv` of a cost whose gradient with respect to the path is `dpath`.
pub fn backward(gpu: &Gpu, root: Root, v: &Tensor, path: &Tensor, dpath: &Tensor, dv: &Tensor) -> Result<Dispatch> {
    let p = params(root, v.shape(), path)?;
    if dpath.shape() != path.shape() || dv.shape() != v.shape() {
        return Err(shape_error("root_path gradient", (path.shape(), v.shape()), (dpath.shape(), dv.shape())));
    }
    let views = [v.view(), path.view(), dpath.view(), dv.view()];
    gpu.dispatch(Kernel::RootPathBackward, &p, &views, [p.batch, 1, 1])
}
