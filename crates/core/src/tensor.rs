//! f32 device tensors with a (batch, channels, frames) shape.

use crate::error::{Result, shape_error};
use crate::gpu::{Gpu, View};

/// Tensor shape. Every tensor in the engine is laid out (batch, channels, frames), frames fastest.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Shape {
    pub batch: usize,
    pub channels: usize,
    pub frames: usize,
}

impl Shape {
    pub const fn new(batch: usize, channels: usize, frames: usize) -> Self {
        Shape { batch, channels, frames }
    }

    pub const fn len(&self) -> usize {
        self.batch * self.channels * self.frames
    }

    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Same batch and frames, other channel count.
    pub const fn with_channels(self, channels: usize) -> Self {
        Shape { channels, ..self }
    }

    /// Same batch and channels, other frame count.
    pub const fn with_frames(self, frames: usize) -> Self {
        Shape { frames, ..self }
    }
}

/// An f32 buffer on the device with its shape.
pub struct Tensor {
    buffer: wgpu::Buffer,
    shape: Shape,
}

impl Tensor {
    /// A zero-filled tensor. Refused with [`crate::Error::TooLarge`] past the device's binding limit.
    pub fn zeros(gpu: &Gpu, shape: Shape) -> Result<Self> {
        let buffer = gpu.storage_buffer("tensor", (shape.len() * 4) as u64)?;
        Ok(Tensor { buffer, shape })
    }

    pub fn from_slice(gpu: &Gpu, shape: Shape, data: &[f32]) -> Result<Self> {
        if data.len() != shape.len() {
            return Err(shape_error("Tensor::from_slice", shape.len(), data.len()));
        }
        let tensor = Self::zeros(gpu, shape)?;
        tensor.upload(gpu, data)?;
        Ok(tensor)
    }

    /// Replaces the contents (queued; lands before the next submit).
    pub fn upload(&self, gpu: &Gpu, data: &[f32]) -> Result<()> {
        if data.len() != self.shape.len() {
            return Err(shape_error("Tensor::upload", self.shape.len(), data.len()));
        }
        gpu.write(self.view(), data);
        Ok(())
    }

    /// Waits for the GPU and copies the contents back.
    pub fn download(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        gpu.read(self.view())
    }

    pub fn shape(&self) -> Shape {
        self.shape
    }

    pub fn len(&self) -> usize {
        self.shape.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shape.is_empty()
    }

    pub fn view(&self) -> View<'_> {
        View { buffer: &self.buffer, offset: 0, size: (self.shape.len() * 4) as u64 }
    }
}

/// A u32 buffer on the device (max-pool switches).
pub struct Indices {
    buffer: wgpu::Buffer,
    len: usize,
}

impl Indices {
    pub fn zeros(gpu: &Gpu, len: usize) -> Result<Self> {
        Ok(Indices { buffer: gpu.storage_buffer("indices", (len * 4) as u64)?, len })
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn view(&self) -> View<'_> {
        View { buffer: &self.buffer, offset: 0, size: (self.len * 4) as u64 }
    }

    pub fn download(&self, gpu: &Gpu) -> Result<Vec<u32>> {
        Ok(bytemuck::pod_collect_to_vec(&gpu.read_bytes(self.view())?))
    }
}
