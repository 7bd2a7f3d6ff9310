//! The GPU context: adapter choice and its failure, limits, typed errors, the pipeline cache and the
//! parameter store's layout.

mod common;

use common::gpu;
use manifold_core::kernels::Kernel;
use manifold_core::ops::activation::{self, Activation};
use manifold_core::{Error, Gpu, ParamStore, Part, Selection, Shape, Tensor, View};

#[test]
fn the_default_adapter_opens() {
    // No adapter is a failure naming the fix (install mesa-vulkan-drivers), never a skip.
    let gpu = Gpu::new().unwrap_or_else(|e| panic!("{e}"));
    assert!(!gpu.adapter_name().is_empty());
}

#[test]
fn no_adapter_is_an_error_that_names_the_fix() {
    let selection = Selection { adapter: Some("no adapter is called this".into()), ..Selection::default() };
    let error = Gpu::with_selection(&selection).err().expect("a made-up adapter name must not open");
    assert!(matches!(error, Error::NoAdapter { .. }), "{error:?}");
    let message = error.to_string();
    assert!(message.contains("mesa-vulkan-drivers"), "{message}");
    assert!(message.contains("no adapter is called this"), "{message}");
}

#[test]
fn a_tensor_past_the_binding_limit_is_refused() {
    let gpu = gpu();
    let frames = (gpu.max_binding_bytes() / 4 + 1) as usize;
    let error = Tensor::zeros(gpu, Shape::new(1, 1, frames)).err().expect("must be refused");
    assert!(matches!(error, Error::TooLarge { .. }), "{error:?}");
    assert!(error.to_string().contains("max_storage_buffer_binding_size"), "{error}");
}

#[test]
fn wgpu_validation_failures_are_typed_errors() {
    let gpu = gpu();
    let x = Tensor::zeros(gpu, Shape::new(1, 4, 16)).unwrap();
    let y = Tensor::zeros(gpu, Shape::new(1, 4, 16)).unwrap();
    // An offset off the storage alignment is invalid in WebGPU.
    let misaligned = View { offset: 4, size: 32, ..x.view() };
    let params = manifold_core::ops::activation::Params { count: 8, kind: 0, _p0: 0, _p1: 0 };
    let error = gpu
        .dispatch(Kernel::ActivationForward, &params, &[misaligned, y.view()], [1, 1, 1])
        .err()
        .expect("a misaligned binding must be refused");
    assert!(matches!(error, Error::Validation { .. }), "{error:?}");
    let error = gpu.dispatch(Kernel::ActivationForward, &params, &[x.view()], [1, 1, 1]).err().unwrap();
    assert!(matches!(error, Error::Shape { .. }), "{error:?}");
}

#[test]
fn each_pipeline_compiles_once() {
    let gpu = Gpu::new().unwrap();
    let x = Tensor::zeros(&gpu, Shape::new(1, 4, 16)).unwrap();
    let y = Tensor::zeros(&gpu, Shape::new(1, 4, 16)).unwrap();
    assert_eq!(gpu.compiled_pipelines(), 0, "nothing compiles before it is used");
    let a = activation::forward(&gpu, Activation::Relu, &x, &y).unwrap();
    let b = activation::forward(&gpu, Activation::Tanh, &y, &x).unwrap();
    gpu.run([&a, &b]).unwrap();
    assert_eq!(gpu.compiled_pipelines(), 1);
}

#[test]
fn parameter_views_are_aligned_and_named() {
    let gpu = gpu();
    let store = ParamStore::new(gpu, &[("enc.weight", 1001), ("enc.bias", 3), ("dec.weight", 17)]).unwrap();
    let align = gpu.storage_alignment();
    for slot in store.slots() {
        assert_eq!((slot.offset * 4) as u64 % align, 0, "{} is misaligned", slot.name);
    }
    assert_eq!(store.parameter_count(), 1021);
    store.upload(gpu, Part::Value, "enc.bias", &[1.0, 2.0, 3.0]).unwrap();
    assert_eq!(store.download(gpu, Part::Value, "enc.bias").unwrap(), [1.0, 2.0, 3.0]);
    assert_eq!(store.download(gpu, Part::Grad, "enc.bias").unwrap(), [0.0; 3]);
    assert!(matches!(store.view(Part::Value, "nope"), Err(Error::UnknownParameter(_))));
    assert!(store.upload(gpu, Part::Value, "enc.bias", &[1.0]).is_err());
}
