//! MSE and L1 penalties: reference against finite differences, GPU against reference, and the
//! reductions bit-for-bit deterministic.

mod common;

use common::{assert_close, assert_gradient, gpu, seeded};
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{l1, mse};
use manifold_core::reference;
use manifold_core::{Shape, Tensor};

const SHAPE: Shape = Shape::new(3, 7, 61);

#[test]
fn reference_backward_matches_finite_differences() {
    let p = seeded(SHAPE.len(), 1);
    let t = seeded(SHAPE.len(), 2);
    let grad = reference::mse::backward(1.0, &p, &t);
    assert_gradient("mse", |p| f64::from(reference::mse::forward(1.0, p, &t)), &p, &grad, 100);

    let mut grad = vec![0.0; p.len()];
    reference::l1::backward(0.01, &p, &mut grad);
    assert_gradient("l1", |x| f64::from(reference::l1::forward(0.01, x)), &p, &grad, 100);
}

#[test]
fn gpu_matches_reference_mse() {
    let gpu = gpu();
    // Large enough for many partial sums.
    let shape = Shape::new(4, 73, 240);
    let p = seeded(shape.len(), 11);
    let t = seeded(shape.len(), 12);
    let (pt, tt) = (Tensor::from_slice(gpu, shape, &p).unwrap(), Tensor::from_slice(gpu, shape, &t).unwrap());
    let grad = Tensor::zeros(gpu, shape).unwrap();
    let losses = Losses::new(gpu, 2).unwrap();
    let [partial, sum] = mse::forward(gpu, &pt, &tt, 0.5, &losses, 1).unwrap();
    let backward = mse::backward(gpu, &pt, &tt, 0.5, &grad).unwrap();
    gpu.run([&partial, &sum, &backward]).unwrap();
    let got = losses.read(gpu).unwrap();
    assert_close("mse loss", &got[1..], &[reference::mse::forward(0.5, &p, &t)], 0.0, 1e-5);
    assert_eq!(got[0], 0.0, "other slots untouched");
    assert_close("mse grad", &grad.download(gpu).unwrap(), &reference::mse::backward(0.5, &p, &t), 1e-9, 1e-5);

    let first = got[1].to_bits();
    for _ in 0..3 {
        gpu.run([&partial, &sum]).unwrap();
        assert_eq!(losses.read(gpu).unwrap()[1].to_bits(), first, "the reduction must give the same bits every run");
    }
}

#[test]
fn gpu_matches_reference_l1() {
    let gpu = gpu();
    let mut x = seeded(SHAPE.len(), 21);
    x[7] = 0.0;
    let start = seeded(SHAPE.len(), 22);
    let xt = Tensor::from_slice(gpu, SHAPE, &x).unwrap();
    let grad = Tensor::from_slice(gpu, SHAPE, &start).unwrap();
    let losses = Losses::new(gpu, 1).unwrap();
    let scale = l1::weight_scale(0.01, 2.0, x.len());
    let [partial, sum] = l1::forward(gpu, xt.view(), scale, &losses, 0).unwrap();
    let backward = l1::backward(gpu, xt.view(), scale, grad.view()).unwrap();
    gpu.run([&partial, &sum, &backward]).unwrap();
    let want = reference::l1::forward(scale, &x);
    assert_close("l1 loss", &losses.read(gpu).unwrap(), &[want], 0.0, 1e-5);
    let mut want_grad = start.clone();
    reference::l1::backward(scale, &x, &mut want_grad);
    assert_close("l1 grad", &grad.download(gpu).unwrap(), &want_grad, 1e-9, 1e-6);
}
