//! conv1d: the reference against finite differences, then the GPU against the reference.

mod common;

use common::{assert_close, assert_gradient, dot, gpu, seeded};
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::reference;
use manifold_core::{Shape, Tensor};

fn flat(gpu: &manifold_core::Gpu, data: &[f32]) -> Tensor {
    Tensor::from_slice(gpu, Shape::new(1, 1, data.len()), data).unwrap()
}

/// (batch, layer, frames): awkward shapes for every width, then every layer of the three networks,
/// batch 64, and the editor's folded decoder. Widths up to 16 take the lanes kernels: widths 4q + 1
/// and 4q + 3, odd channel counts, frames past a whole tile.
fn cases() -> Vec<(usize, Conv1d, usize)> {
    let mut cases: Vec<_> =
        [1, 3, 25, 45, 65].into_iter().map(|width| (3, Conv1d { c_in: 5, c_out: 7, width }, 61)).collect();
    cases.extend([
        (2, Conv1d { c_in: 73, c_out: 256, width: 25 }, 240),
        (1, Conv1d { c_in: 256, c_out: 73, width: 25 }, 240),
        (2, Conv1d { c_in: 7, c_out: 64, width: 45 }, 240),
        (1, Conv1d { c_in: 64, c_out: 128, width: 25 }, 240),
        (1, Conv1d { c_in: 128, c_out: 256, width: 15 }, 120),
        (1, Conv1d { c_in: 64, c_out: 5, width: 45 }, 62),
        (1, Conv1d { c_in: 3, c_out: 64, width: 65 }, 30),
        (64, Conv1d { c_in: 7, c_out: 64, width: 45 }, 30),
        (1, Conv1d { c_in: 256, c_out: 146, width: 13 }, 120),
        (1, Conv1d { c_in: 3, c_out: 1, width: 7 }, 5),
    ]);
    cases.extend([5, 11, 13, 15].into_iter().map(|width| (2, Conv1d { c_in: 9, c_out: 13, width }, 37)));
    cases
}

/// On a device with subgroups (lavapipe has them) both kernel families meet their own cases; on one
/// without, every case takes the frame-quads kernels, which are then what the tests below check.
#[test]
fn cases_cover_both_kernel_families() {
    let gpu = gpu();
    let cases = cases();
    let lanes = cases.iter().filter(|(_, layer, _)| conv1d::uses_lanes(gpu, *layer)).count();
    let folded = conv1d::uses_lanes(gpu, Conv1d { c_in: 256, c_out: 146, width: 13 });
    if gpu.subgroups() {
        assert!(lanes >= 8, "the lanes kernels need their own cases: {lanes}");
        assert!(folded, "the editor's decoder takes the lanes kernels");
    } else {
        assert_eq!(lanes, 0, "{}: no subgroups, so no lanes kernels", gpu.adapter_name());
    }
    assert!(cases.len() - lanes >= 8, "the frame-quads kernels need their own cases: {}", cases.len() - lanes);
}

#[test]
fn reference_backward_matches_finite_differences() {
    let layer = Conv1d { c_in: 3, c_out: 4, width: 5 };
    let (batch, frames) = (2, 9);
    let x = seeded(batch * 3 * frames, 1);
    let w = seeded(layer.weight_len(), 2);
    let b = seeded(4, 3);
    let r = seeded(batch * 4 * frames, 4);
    let loss = |x: &[f32], w: &[f32], b: &[f32]| dot(&reference::conv1d::forward(layer, batch, frames, x, w, b), &r);
    let dx = reference::conv1d::backward_input(layer, batch, frames, &r, &w);
    let dw = reference::conv1d::backward_weight(layer, batch, frames, &x, &r);
    let db = reference::conv1d::backward_bias(4, batch, frames, &r);
    assert_gradient("conv1d dx", |x| loss(x, &w, &b), &x, &dx, 54);
    assert_gradient("conv1d dw", |w| loss(&x, w, &b), &w, &dw, 60);
    assert_gradient("conv1d db", |b| loss(&x, &w, b), &b, &db, 4);
}

#[test]
fn gpu_matches_reference_forward() {
    let gpu = gpu();
    for (seed, (batch, layer, frames)) in cases().into_iter().enumerate() {
        let seed = seed as u64 * 10;
        let shape = Shape::new(batch, layer.c_in, frames);
        let x = seeded(shape.len(), seed);
        let w = seeded(layer.weight_len(), seed + 1);
        let b = seeded(layer.c_out, seed + 2);
        let (xt, wt, bt) = (Tensor::from_slice(gpu, shape, &x).unwrap(), flat(gpu, &w), flat(gpu, &b));
        let y = Tensor::zeros(gpu, shape.with_channels(layer.c_out)).unwrap();
        let op = conv1d::forward(gpu, layer, &xt, wt.view(), bt.view(), &y).unwrap();
        gpu.run(&op).unwrap();
        let want = reference::conv1d::forward(layer, batch, frames, &x, &w, &b);
        assert_close(&format!("conv1d forward {layer:?} {shape:?}"), &y.download(gpu).unwrap(), &want, 1e-4, 1e-4);
    }
}

#[test]
fn gpu_matches_reference_backward_input() {
    let gpu = gpu();
    for (seed, (batch, layer, frames)) in cases().into_iter().enumerate() {
        let seed = seed as u64 * 10 + 3;
        let shape = Shape::new(batch, layer.c_out, frames);
        let dy = seeded(shape.len(), seed);
        let w = seeded(layer.weight_len(), seed + 1);
        let (dyt, wt) = (Tensor::from_slice(gpu, shape, &dy).unwrap(), flat(gpu, &w));
        let dx = Tensor::zeros(gpu, shape.with_channels(layer.c_in)).unwrap();
        let op = conv1d::backward_input(gpu, layer, &dyt, wt.view(), &dx).unwrap();
        gpu.run(&op).unwrap();
        let want = reference::conv1d::backward_input(layer, batch, frames, &dy, &w);
        assert_close(
            &format!("conv1d backward_input {layer:?} {shape:?}"),
            &dx.download(gpu).unwrap(),
            &want,
            1e-4,
            1e-4,
        );
    }
}

#[test]
fn gpu_matches_reference_backward_weight_and_bias() {
    let gpu = gpu();
    for (seed, (batch, layer, frames)) in cases().into_iter().enumerate() {
        let seed = seed as u64 * 10 + 5;
        let shape = Shape::new(batch, layer.c_in, frames);
        let x = seeded(shape.len(), seed);
        let dy = seeded(batch * layer.c_out * frames, seed + 1);
        let xt = Tensor::from_slice(gpu, shape, &x).unwrap();
        let dyt = Tensor::from_slice(gpu, shape.with_channels(layer.c_out), &dy).unwrap();
        let dw = Tensor::zeros(gpu, Shape::new(1, 1, layer.weight_len())).unwrap();
        let db = Tensor::zeros(gpu, Shape::new(1, 1, layer.c_out)).unwrap();
        let weight = conv1d::backward_weight(gpu, layer, &xt, &dyt, dw.view(), false).unwrap();
        let bias = conv1d::backward_bias(gpu, layer, &dyt, db.view(), false).unwrap();
        gpu.run(weight.iter().chain([&bias])).unwrap();
        let name = format!("{layer:?} {shape:?}");
        // Sums over batch x frames terms: scale the tolerance with their magnitude.
        let want = reference::conv1d::backward_weight(layer, batch, frames, &x, &dy);
        assert_close(&format!("conv1d backward_weight {name}"), &dw.download(gpu).unwrap(), &want, 1e-3, 1e-4);
        let want = reference::conv1d::backward_bias(layer.c_out, batch, frames, &dy);
        assert_close(&format!("conv1d backward_bias {name}"), &db.download(gpu).unwrap(), &want, 1e-3, 1e-4);
    }
}

#[test]
fn backward_weight_accumulates_when_asked() {
    let gpu = gpu();
    let layer = Conv1d { c_in: 5, c_out: 7, width: 3 };
    let shape = Shape::new(3, 5, 61);
    let x = seeded(shape.len(), 71);
    let dy = seeded(3 * 7 * 61, 72);
    let start = seeded(layer.weight_len(), 73);
    let xt = Tensor::from_slice(gpu, shape, &x).unwrap();
    let dyt = Tensor::from_slice(gpu, shape.with_channels(7), &dy).unwrap();
    let dw = flat(gpu, &start);
    let op = conv1d::backward_weight(gpu, layer, &xt, &dyt, dw.view(), true).unwrap();
    gpu.run(&op).unwrap();
    let want: Vec<f32> =
        reference::conv1d::backward_weight(layer, 3, 61, &x, &dy).iter().zip(&start).map(|(g, s)| g + s).collect();
    assert_close("conv1d backward_weight accumulate", &dw.download(gpu).unwrap(), &want, 1e-3, 1e-4);
}

#[test]
fn shape_errors_are_typed() {
    let gpu = gpu();
    let layer = Conv1d { c_in: 5, c_out: 7, width: 4 };
    let x = Tensor::zeros(gpu, Shape::new(1, 5, 8)).unwrap();
    let w = Tensor::zeros(gpu, Shape::new(1, 1, 5 * 7 * 4)).unwrap();
    let b = Tensor::zeros(gpu, Shape::new(1, 1, 7)).unwrap();
    let y = Tensor::zeros(gpu, Shape::new(1, 7, 8)).unwrap();
    let error = conv1d::forward(gpu, layer, &x, w.view(), b.view(), &y).err().expect("even width must be refused");
    assert!(error.to_string().contains("odd kernel width"), "{error}");
    let layer = Conv1d { c_in: 6, c_out: 7, width: 3 };
    let error = conv1d::forward(gpu, layer, &x, w.view(), b.view(), &y).err().expect("wrong channels must be refused");
    assert!(error.to_string().contains("6 input channels"), "{error}");
}
