//! Max-pool, depool, activations and dropout: reference against finite differences, GPU against
//! reference, and the seeded masks replayable.

mod common;

use common::{assert_close, assert_gradient, dot, gpu, seeded};
use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::dropout::Dropout;
use manifold_core::ops::{bias, dropout, maxpool};
use manifold_core::reference;
use manifold_core::{Indices, Seed, Shape, Tensor};

const SHAPE: Shape = Shape::new(3, 5, 62);

#[test]
fn reference_backward_matches_finite_differences() {
    // Finite differences step 1e-2: keep pairs and ReLU inputs further apart than that, so no
    // probe crosses a kink.
    let base = seeded(SHAPE.len() / 2, 1);
    let sides = seeded(SHAPE.len() / 2, 4);
    let x: Vec<f32> = base
        .iter()
        .zip(&sides)
        .flat_map(|(&v, &side)| [0.8 * v, 0.8 * v + if side > 0.0 { 0.1 } else { -0.1 }])
        .map(|v| if v.abs() < 0.03 { v + 0.06 } else { v })
        .collect();
    let half = seeded(SHAPE.len() / 2, 2);
    let r = seeded(SHAPE.len(), 3);

    let (_, argmax) = reference::maxpool::forward(&x);
    let dx = reference::maxpool::backward(&half, &argmax);
    assert_gradient("maxpool", |x| dot(&reference::maxpool::forward(x).0, &half), &x, &dx, 100);

    for mode in [Depool::Spread, Depool::Random(Seed(9))] {
        let dh = reference::depool::backward(mode, &r);
        assert_gradient("depool", |h| dot(&reference::depool::forward(mode, h), &r), &half, &dh, 100);
    }

    for kind in [Activation::Relu, Activation::Tanh, Activation::Atanh] {
        // atanh is defined on (-1, 1): keep the probe away from the ends.
        let x: Vec<f32> = x.iter().map(|v| v * 0.9).collect();
        let dx = reference::activation::backward(kind, &x, &r);
        let f = |x: &[f32]| dot(&reference::activation::forward(kind, x), &r);
        assert_gradient(&format!("{kind:?}"), f, &x, &dx, 100);
    }

    for layer in [Dropout::new(0.25), Dropout::new(0.25).sparing(1..3)] {
        let dx = reference::dropout::backward(&layer, Seed(5), SHAPE, &r);
        let f = |x: &[f32]| dot(&reference::dropout::forward(&layer, Seed(5), SHAPE, x), &r);
        assert_gradient(&format!("{layer:?}"), f, &x, &dx, 100);
    }
}

#[test]
fn gpu_matches_reference_maxpool() {
    let gpu = gpu();
    let mut x = seeded(SHAPE.len(), 11);
    x[4] = x[5]; // a tie: the first slot wins
    let xt = Tensor::from_slice(gpu, SHAPE, &x).unwrap();
    let pooled = SHAPE.with_frames(SHAPE.frames / 2);
    let y = Tensor::zeros(gpu, pooled).unwrap();
    let argmax = Indices::zeros(gpu, pooled.len()).unwrap();
    let dy = seeded(pooled.len(), 12);
    let dyt = Tensor::from_slice(gpu, pooled, &dy).unwrap();
    let dx = Tensor::zeros(gpu, SHAPE).unwrap();
    let ops = [maxpool::forward(gpu, &xt, &y, &argmax).unwrap(), maxpool::backward(gpu, &dyt, &argmax, &dx).unwrap()];
    gpu.run(&ops).unwrap();
    let (want_y, want_argmax) = reference::maxpool::forward(&x);
    assert_close("maxpool forward", &y.download(gpu).unwrap(), &want_y, 0.0, 0.0);
    assert_eq!(argmax.download(gpu).unwrap(), want_argmax, "maxpool argmax");
    let want_dx = reference::maxpool::backward(&dy, &want_argmax);
    assert_close("maxpool backward", &dx.download(gpu).unwrap(), &want_dx, 0.0, 0.0);
}

#[test]
fn gpu_matches_reference_depool() {
    let gpu = gpu();
    let small = SHAPE.with_frames(31);
    let x = seeded(small.len(), 21);
    let dy = seeded(SHAPE.len(), 22);
    for mode in [Depool::Spread, Depool::Random(Seed(0xDEAD_BEEF_0123))] {
        let xt = Tensor::from_slice(gpu, small, &x).unwrap();
        let y = Tensor::zeros(gpu, SHAPE).unwrap();
        let dyt = Tensor::from_slice(gpu, SHAPE, &dy).unwrap();
        let dx = Tensor::zeros(gpu, small).unwrap();
        let ops = [depool::forward(gpu, mode, &xt, &y).unwrap(), depool::backward(gpu, mode, &dyt, &dx).unwrap()];
        gpu.run(&ops).unwrap();
        let got_y = y.download(gpu).unwrap();
        assert_close(&format!("depool {mode:?} forward"), &got_y, &reference::depool::forward(mode, &x), 0.0, 0.0);
        let want_dx = reference::depool::backward(mode, &dy);
        assert_close(&format!("depool {mode:?} backward"), &dx.download(gpu).unwrap(), &want_dx, 1e-7, 0.0);
        if let Depool::Random(_) = mode {
            // Exactly one slot of each pair keeps the value, and both slots get used.
            let kept_second = got_y.chunks(2).filter(|pair| pair[0] == 0.0).count();
            assert!(got_y.chunks(2).all(|pair| pair[0] == 0.0 || pair[1] == 0.0));
            let fraction = kept_second as f32 / small.len() as f32;
            assert!((0.4..0.6).contains(&fraction), "random depool picks the second slot {fraction} of the time");
        }
    }
}

#[test]
fn gpu_matches_reference_activations() {
    let gpu = gpu();
    let mut x: Vec<f32> = seeded(SHAPE.len(), 31).iter().map(|v| v * 0.99).collect();
    // Past atanh's clamp: finite, with a zero gradient.
    x[7] = 1.5;
    x[8] = -2.0;
    let dy = seeded(SHAPE.len(), 32);
    for kind in [Activation::Relu, Activation::Tanh, Activation::Atanh] {
        let xt = Tensor::from_slice(gpu, SHAPE, &x).unwrap();
        let y = Tensor::zeros(gpu, SHAPE).unwrap();
        let dyt = Tensor::from_slice(gpu, SHAPE, &dy).unwrap();
        let dx = Tensor::zeros(gpu, SHAPE).unwrap();
        let ops = [
            activation::forward(gpu, kind, &xt, &y).unwrap(),
            activation::backward(gpu, kind, &xt, &dyt, &dx).unwrap(),
        ];
        gpu.run(&ops).unwrap();
        let want = reference::activation::forward(kind, &x);
        assert_close(&format!("{kind:?} forward"), &y.download(gpu).unwrap(), &want, 1e-6, 1e-5);
        let want = reference::activation::backward(kind, &x, &dy);
        assert_close(&format!("{kind:?} backward"), &dx.download(gpu).unwrap(), &want, 1e-6, 1e-4);
        if kind == Activation::Atanh {
            assert!(want[7] == 0.0 && want[8] == 0.0, "atanh's gradient past the clamp");
            assert!(y.download(gpu).unwrap().iter().all(|v| v.is_finite()), "atanh past the clamp is finite");
        }
    }
}

/// The dropout `layer` on the GPU, forward of `x` and backward of `dy`, with masks from `seed`.
fn gpu_dropout(layer: &Dropout, seed: Seed, x: &[f32], dy: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let gpu = gpu();
    let xt = Tensor::from_slice(gpu, SHAPE, x).unwrap();
    let y = Tensor::zeros(gpu, SHAPE).unwrap();
    let dyt = Tensor::from_slice(gpu, SHAPE, dy).unwrap();
    let dx = Tensor::zeros(gpu, SHAPE).unwrap();
    let ops =
        [dropout::forward(gpu, layer, seed, &xt, &y).unwrap(), dropout::backward(gpu, layer, seed, &dyt, &dx).unwrap()];
    gpu.run(&ops).unwrap();
    (y.download(gpu).unwrap(), dx.download(gpu).unwrap())
}

#[test]
fn gpu_matches_reference_dropout_and_replays_exactly() {
    let layer = Dropout::new(0.25);
    let x = seeded(SHAPE.len(), 41);
    let dy = seeded(SHAPE.len(), 42);
    let run = |seed: Seed| gpu_dropout(&layer, seed, &x, &dy);
    let seed = Seed(0x1234_5678_9ABC);
    let (y, dx) = run(seed);
    assert_close("dropout forward", &y, &reference::dropout::forward(&layer, seed, SHAPE, &x), 0.0, 1e-7);
    assert_close("dropout backward", &dx, &reference::dropout::backward(&layer, seed, SHAPE, &dy), 0.0, 1e-7);
    let dropped = y.iter().filter(|&&v| v == 0.0).count() as f32 / y.len() as f32;
    assert!((0.2..0.3).contains(&dropped), "dropout 0.25 dropped {dropped}");
    let (again, _) = run(seed);
    assert_eq!(bits(&y), bits(&again), "the same seed must replay the same mask");
    let (other, _) = run(seed.derive(1));
    assert_ne!(bits(&y), bits(&other), "another seed must give another mask");
}

#[test]
fn spared_channels_pass_unchanged_and_the_rest_keep_their_mask() {
    let gpu = gpu();
    let (plain, spared) = (Dropout::new(0.5), Dropout::new(0.5).sparing(1..3));
    let x = seeded(SHAPE.len(), 43);
    let dy = seeded(SHAPE.len(), 44);
    let seed = Seed(77);
    let (y, dx) = gpu_dropout(&spared, seed, &x, &dy);
    assert_close("spared forward", &y, &reference::dropout::forward(&spared, seed, SHAPE, &x), 0.0, 1e-7);
    assert_close("spared backward", &dx, &reference::dropout::backward(&spared, seed, SHAPE, &dy), 0.0, 1e-7);
    let (y_plain, _) = gpu_dropout(&plain, seed, &x, &dy);
    let channel = |i: usize| i / SHAPE.frames % SHAPE.channels;
    for i in 0..SHAPE.len() {
        if (1..3).contains(&channel(i)) {
            assert_eq!(y[i].to_bits(), x[i].to_bits(), "element {i}, channel {}: spared, must pass as is", channel(i));
            assert_eq!(dx[i].to_bits(), dy[i].to_bits(), "element {i}: its gradient must pass as is");
        } else {
            assert_eq!(y[i].to_bits(), y_plain[i].to_bits(), "element {i}, channel {}: not spared", channel(i));
        }
    }
    // Channels beyond the tensor's are refused, naming them.
    let xt = Tensor::from_slice(gpu, SHAPE, &x).unwrap();
    let beyond = Dropout::new(0.5).sparing(4..6);
    let error = dropout::forward(gpu, &beyond, seed, &xt, &xt).map(|_| ()).unwrap_err().to_string();
    assert!(error.contains("4..6") && error.contains("within the 5"), "{error}");
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn gpu_matches_reference_bias() {
    let gpu = gpu();
    let x = seeded(SHAPE.len(), 51);
    let b = seeded(SHAPE.channels, 52);
    let dy = seeded(SHAPE.len(), 53);
    let previous = seeded(SHAPE.channels, 54);
    for (scale, accumulate) in [(1.0, false), (-1.0, true)] {
        let xt = Tensor::from_slice(gpu, SHAPE, &x).unwrap();
        let bt = Tensor::from_slice(gpu, Shape::new(1, SHAPE.channels, 1), &b).unwrap();
        let dyt = Tensor::from_slice(gpu, SHAPE, &dy).unwrap();
        let db = Tensor::from_slice(gpu, Shape::new(1, SHAPE.channels, 1), &previous).unwrap();
        let ops = [
            bias::forward(gpu, &xt, bt.view(), scale).unwrap(),
            bias::backward(gpu, &dyt, scale, db.view(), accumulate).unwrap(),
        ];
        gpu.run(&ops).unwrap();
        let want = reference::bias::forward(SHAPE, &x, &b, scale);
        assert_close("bias forward", &xt.download(gpu).unwrap(), &want, 0.0, 0.0);
        let mut want = reference::bias::backward(SHAPE, &dy, scale);
        if accumulate {
            want.iter_mut().zip(&previous).for_each(|(w, p)| *w += p);
        }
        assert_close("bias backward", &db.download(gpu).unwrap(), &want, 1e-5, 1e-5);
    }
    let db = reference::bias::backward(SHAPE, &dy, -1.0);
    assert_gradient("bias", |b| -dot(&reference::bias::forward(SHAPE, &x, b, 1.0), &dy), &b, &db, SHAPE.channels);
}
