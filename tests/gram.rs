//! Gram matrices: reference against finite differences, GPU against reference.

mod common;

use common::{assert_close, assert_gradient, dot, gpu, seeded};
use manifold_core::ops::gram::{self, GramScale};
use manifold_core::reference;
use manifold_core::{Shape, Tensor};

#[test]
fn reference_backward_matches_finite_differences() {
    let (batch, channels, frames) = (2, 5, 9);
    let h = seeded(batch * channels * frames, 1);
    let r = seeded(batch * channels * channels, 2);
    for scale in [GramScale::Sum, GramScale::PerFrame] {
        let dh = reference::gram::backward(scale, batch, channels, frames, &h, &r);
        let loss = |h: &[f32]| dot(&reference::gram::forward(scale, batch, channels, frames, h), &r);
        assert_gradient(&format!("gram {scale:?}"), loss, &h, &dh, 90);
    }
}

#[test]
fn gpu_matches_reference() {
    let gpu = gpu();
    for (scale, shape) in [(GramScale::Sum, Shape::new(3, 7, 61)), (GramScale::PerFrame, Shape::new(2, 256, 120))] {
        let h = seeded(shape.len(), 11);
        let gshape = Shape::new(shape.batch, shape.channels, shape.channels);
        let dg = seeded(gshape.len(), 12);
        let ht = Tensor::from_slice(gpu, shape, &h).unwrap();
        let g = Tensor::zeros(gpu, gshape).unwrap();
        let dgt = Tensor::from_slice(gpu, gshape, &dg).unwrap();
        let dh = Tensor::zeros(gpu, shape).unwrap();
        let ops =
            [gram::forward(gpu, scale, &ht, &g).unwrap(), gram::backward(gpu, scale, &ht, &dgt, &dh, false).unwrap()];
        gpu.run(&ops).unwrap();
        let (b, c, f) = (shape.batch, shape.channels, shape.frames);
        let want = reference::gram::forward(scale, b, c, f, &h);
        assert_close(&format!("gram {scale:?} forward"), &g.download(gpu).unwrap(), &want, 1e-4, 1e-4);
        let want = reference::gram::backward(scale, b, c, f, &h, &dg);
        assert_close(&format!("gram {scale:?} backward"), &dh.download(gpu).unwrap(), &want, 1e-4, 1e-4);
        // Accumulating adds the same gradient again.
        gpu.run(&[gram::backward(gpu, scale, &ht, &dgt, &dh, true).unwrap()]).unwrap();
        let twice: Vec<f32> = want.iter().map(|v| 2.0 * v).collect();
        assert_close(&format!("gram {scale:?} backward, accumulated"), &dh.download(gpu).unwrap(), &twice, 2e-4, 1e-4);
    }
}
