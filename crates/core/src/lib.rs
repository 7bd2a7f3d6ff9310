//! Manifold's GPU engine. Every layer, backward pass and optimiser step is a WGSL compute kernel in
//! `shaders/`, dispatched through wgpu; each has a plain-loop CPU reference of the same name in
//! [`mod@reference`] that the tests hold it to.
//!
//! | piece | where |
//! |---|---|
//! | adapter, device, pipeline cache, dispatch, readback | [`gpu`] |
//! | the kernel table (entry points and bindings) | [`kernels`] |
//! | tensors `(batch, channels, frames)` | [`tensor`] |
//! | flat parameters, gradients and Adam moments | [`params`] |
//! | GPU ops | [`ops`] |
//! | CPU references | [`mod@reference`] |

pub mod error;
pub mod gpu;
pub mod kernels;
pub mod ops;
pub mod params;
pub mod reference;
pub mod rng;
pub mod tensor;

pub use error::{Error, Result};
pub use gpu::{Dispatch, Gpu, Selection, View};
pub use params::{ParamStore, Part};
pub use rng::Seed;
pub use tensor::{Indices, Shape, Tensor};
