//! The flat parameter store: every parameter of a model, its gradient and both Adam moments in four
//! buffers with the same named views, so Adam is one dispatch and a checkpoint is one blob plus an index.

use crate::error::{Error, Result};
use crate::gpu::{Gpu, View};

/// Where one named parameter lives in the flat buffers, in f32 elements.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Slot {
    pub name: String,
    pub offset: usize,
    pub len: usize,
}

/// Which of the four flat buffers.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Part {
    Value,
    Grad,
    FirstMoment,
    SecondMoment,
}

pub struct ParamStore {
    slots: Vec<Slot>,
    len: usize,
    value: wgpu::Buffer,
    grad: wgpu::Buffer,
    m: wgpu::Buffer,
    v: wgpu::Buffer,
}

impl ParamStore {
    /// Lays out `(name, len)` parameters, each starting on the device's storage-offset alignment.
    /// All four buffers start zeroed.
    pub fn new(gpu: &Gpu, layout: &[(&str, usize)]) -> Result<Self> {
        let align = (gpu.storage_alignment() / 4) as usize;
        let mut slots = Vec::with_capacity(layout.len());
        let mut offset = 0;
        for &(name, len) in layout {
            slots.push(Slot { name: name.to_string(), offset, len });
            offset = (offset + len).next_multiple_of(align);
        }
        let bytes = (offset * 4) as u64;
        Ok(ParamStore {
            slots,
            len: offset,
            value: gpu.storage_buffer("parameters", bytes)?,
            grad: gpu.storage_buffer("gradients", bytes)?,
            m: gpu.storage_buffer("adam first moments", bytes)?,
            v: gpu.storage_buffer("adam second moments", bytes)?,
        })
    }

    /// Length of each flat buffer in f32s, alignment padding included.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of real parameters, padding excluded.
    pub fn parameter_count(&self) -> usize {
        self.slots.iter().map(|s| s.len).sum()
    }

    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    pub fn slot(&self, name: &str) -> Result<&Slot> {
        self.slots.iter().find(|s| s.name == name).ok_or_else(|| Error::UnknownParameter(name.to_string()))
    }

    fn buffer(&self, part: Part) -> &wgpu::Buffer {
        match part {
            Part::Value => &self.value,
            Part::Grad => &self.grad,
            Part::FirstMoment => &self.m,
            Part::SecondMoment => &self.v,
        }
    }

    /// The named parameter's range in one of the four buffers.
    pub fn view(&self, part: Part, name: &str) -> Result<View<'_>> {
        let slot = self.slot(name)?;
        Ok(View { buffer: self.buffer(part), offset: (slot.offset * 4) as u64, size: (slot.len * 4) as u64 })
    }

    /// The whole flat buffer.
    pub fn all(&self, part: Part) -> View<'_> {
        View { buffer: self.buffer(part), offset: 0, size: (self.len * 4) as u64 }
    }

    pub fn upload(&self, gpu: &Gpu, part: Part, name: &str, data: &[f32]) -> Result<()> {
        let slot = self.slot(name)?;
        if data.len() != slot.len {
            return Err(crate::error::shape_error("ParamStore::upload", slot.len, data.len()));
        }
        gpu.write(self.view(part, name)?, data);
        Ok(())
    }

    pub fn download(&self, gpu: &Gpu, part: Part, name: &str) -> Result<Vec<f32>> {
        gpu.read(self.view(part, name)?)
    }
}
