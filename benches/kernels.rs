//! Kernel benchmarks (divan): the same set as `manifold bench`, at the models' real shapes. Each
//! sample submits and waits, so the clock stops only after the GPU has finished. Correctness is the
//! tests' job; `manifold bench` also validates each kernel before timing it.
//!
//! Run: `cargo bench -p manifold-model --bench kernels`

use std::sync::OnceLock;

use manifold_core::ops::adam::Adam;
use manifold_core::ops::conv1d::{self as conv, Conv1d};
use manifold_core::ops::fma;
use manifold_core::{Dispatch, Gpu, Seed, Shape, Tensor};
use manifold_model::{Autoencoder, AutoencoderConfig};

fn main() {
    divan::main();
}

fn gpu() -> &'static Gpu {
    static GPU: OnceLock<Gpu> = OnceLock::new();
    GPU.get_or_init(|| Gpu::new().unwrap_or_else(|e| panic!("{e}")))
}

fn filled(shape: Shape) -> Tensor {
    let data: Vec<f32> = (0..shape.len()).map(|i| manifold_core::rng::uniform(i as u32, Seed(1)) - 0.5).collect();
    Tensor::from_slice(gpu(), shape, &data).unwrap()
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn fma_peak(bencher: divan::Bencher) {
    let out = Tensor::zeros(gpu(), Shape::new(1, 1, 64 * 1024)).unwrap();
    let op = fma::peak(gpu(), 4096, &out).unwrap();
    gpu().run([&op]).unwrap();
    bencher.bench(|| gpu().run([&op]).unwrap());
}

mod conv1d {
    use super::*;

    const LAYER: Conv1d = Conv1d { c_in: 73, c_out: 256, width: 25 };
    const INPUT: Shape = Shape::new(16, 73, 240);

    fn run(bencher: divan::Bencher, ops: [Dispatch; 3]) {
        gpu().run(&ops).unwrap();
        bencher.bench(|| gpu().run(&ops).unwrap());
    }

    #[divan::bench(sample_count = 10, sample_size = 1)]
    fn forward(bencher: divan::Bencher) {
        let (x, w, b) = (filled(INPUT), filled(Shape::new(1, 1, LAYER.weight_len())), filled(Shape::new(1, 1, 256)));
        let y = Tensor::zeros(gpu(), INPUT.with_channels(256)).unwrap();
        run(bencher, conv::forward(gpu(), LAYER, &x, w.view(), b.view(), &y).unwrap());
    }

    #[divan::bench(sample_count = 10, sample_size = 1)]
    fn backward_input(bencher: divan::Bencher) {
        let (dy, w) = (filled(INPUT.with_channels(256)), filled(Shape::new(1, 1, LAYER.weight_len())));
        let dx = Tensor::zeros(gpu(), INPUT).unwrap();
        run(bencher, conv::backward_input(gpu(), LAYER, &dy, w.view(), &dx).unwrap());
    }

    #[divan::bench(sample_count = 10, sample_size = 1)]
    fn backward_weight(bencher: divan::Bencher) {
        let (x, dy) = (filled(INPUT), filled(INPUT.with_channels(256)));
        let dw = Tensor::zeros(gpu(), Shape::new(1, 1, LAYER.weight_len())).unwrap();
        run(bencher, conv::backward_weight(gpu(), LAYER, &x, &dy, dw.view(), false).unwrap());
    }
}

#[divan::bench(args = [1, 16, 64], sample_count = 3, sample_size = 1)]
fn cae_train_step(bencher: divan::Bencher, batch: usize) {
    let gpu = gpu();
    let model = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(7)).unwrap();
    let shape = Shape::new(batch, 73, 240);
    let mut step = model.train_step(gpu, shape, Adam::default(), Seed(7)).unwrap();
    step.input().upload(gpu, &vec![0.1; shape.len()]).unwrap();
    step.step(gpu, true).unwrap();
    bencher.counter(divan::counter::ItemsCount::new(batch)).bench_local(|| {
        step.step(gpu, false).unwrap();
        gpu.wait().unwrap();
    });
}
