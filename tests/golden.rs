//! Golden check against the authors' released CAE weights.
//!
//! `$MANIFOLD_SHARED/data/holden-release/golden_cae_flip.npz` was produced by `golden_ref.py` beside
//! it, an independent float64 numpy forward pass of `network_core.npz`:
//!   H = maxpool2(relu(conv(X, W_enc[..., ::-1]) + b_enc)),  Y = conv(depool_spread(H), W_dec[..., ::-1]) + b_dec
//! with X[c,t] = 0.5 sin(0.05 (t+1)(c+1)), 73 x 240, zero "same" padding 12, dropout off. Theano's
//! convolution is a true convolution, so the stored kernels are reversed in time before use with our
//! cross-correlation kernel. `golden_cae_noflip.npz` is the same pass without the reversal; its
//! Y[10,100] differs by about 3e-2, so a wrong orientation cannot pass.

mod common;

use common::{assert_close, gpu, shared_file};
use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::maxpool;
use manifold_core::{Gpu, Indices, Shape, Tensor};
use manifold_model::npz::{self, NpyArray};

fn read_npz(path: &std::path::Path) -> std::collections::HashMap<String, NpyArray> {
    npz::read(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Reverses the last (time) axis of a (c_out, c_in, width) kernel.
fn flip(w: &NpyArray) -> Vec<f32> {
    let width = w.shape[2];
    w.data.chunks(width).flat_map(|taps| taps.iter().rev().copied()).collect()
}

fn flat(gpu: &Gpu, data: &[f32]) -> Tensor {
    Tensor::from_slice(gpu, Shape::new(1, 1, data.len()), data).unwrap()
}

/// Runs the CAE with inference settings and returns (H, Y).
fn cae(gpu: &Gpu, x: &[f32], w_enc: &[f32], b_enc: &[f32], w_dec: &[f32], b_dec: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let input = Shape::new(1, 73, 240);
    let enc = Conv1d { c_in: 73, c_out: 256, width: 25 };
    let dec = Conv1d { c_in: 256, c_out: 73, width: 25 };
    let x = Tensor::from_slice(gpu, input, x).unwrap();
    let (we, be, wd, bd) = (flat(gpu, w_enc), flat(gpu, b_enc), flat(gpu, w_dec), flat(gpu, b_dec));
    let z = Tensor::zeros(gpu, input.with_channels(256)).unwrap();
    let a = Tensor::zeros(gpu, input.with_channels(256)).unwrap();
    let hidden = Shape::new(1, 256, 120);
    let h = Tensor::zeros(gpu, hidden).unwrap();
    let argmax = Indices::zeros(gpu, hidden.len()).unwrap();
    let u = Tensor::zeros(gpu, input.with_channels(256)).unwrap();
    let y = Tensor::zeros(gpu, input).unwrap();
    let mut ops = Vec::from(conv1d::forward(gpu, enc, &x, we.view(), be.view(), &z).unwrap());
    ops.push(activation::forward(gpu, Activation::Relu, &z, &a).unwrap());
    ops.push(maxpool::forward(gpu, &a, &h, &argmax).unwrap());
    ops.push(depool::forward(gpu, Depool::Spread, &h, &u).unwrap());
    ops.extend(conv1d::forward(gpu, dec, &u, wd.view(), bd.view(), &y).unwrap());
    gpu.run(&ops).unwrap();
    (h.download(gpu).unwrap(), y.download(gpu).unwrap())
}

#[test]
fn cae_reproduces_released_weights() {
    let test = "golden::cae_reproduces_released_weights";
    let Some(weights) = shared_file(test, "data/holden-release/network_core.npz") else {
        return;
    };
    let flipped = shared_file(test, "data/holden-release/golden_cae_flip.npz").unwrap();
    let unflipped = shared_file(test, "data/holden-release/golden_cae_noflip.npz").unwrap();
    let core = read_npz(&weights);
    let golden = read_npz(&flipped);
    let wrong = read_npz(&unflipped);
    assert_eq!(core["L000_L001_W"].shape, [256, 73, 25]);
    assert_eq!(core["L001_L002_W"].shape, [73, 256, 25]);
    let gpu = gpu();
    let (b_enc, b_dec) = (&core["L000_L002_b"].data, &core["L001_L003_b"].data);

    let (h, y) = cae(gpu, &golden["X"].data, &flip(&core["L000_L001_W"]), b_enc, &flip(&core["L001_L002_W"]), b_dec);
    assert_close("golden H", &h, &golden["H"].data, 1e-4, 0.0);
    assert_close("golden Y", &y, &golden["Y"].data, 1e-4, 0.0);
    assert!((y[10 * 240 + 100] - -0.014_418_8).abs() < 1e-5, "Y[10,100] = {}", y[10 * 240 + 100]);

    // The stored orientation reproduces the deliberately wrong vectors, and is far from the right ones.
    let (_, y_wrong) = cae(gpu, &golden["X"].data, &core["L000_L001_W"].data, b_enc, &core["L001_L002_W"].data, b_dec);
    assert_close("noflip Y", &y_wrong, &wrong["Y"].data, 1e-4, 0.0);
    assert!((y_wrong[10 * 240 + 100] - y[10 * 240 + 100]).abs() > 1e-2);
}
