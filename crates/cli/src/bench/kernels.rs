//! The kernel benchmarks: the FMA peak, and conv1d's forward and backward at the networks' shapes.

use anyhow::Result;
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::fma;
use manifold_core::{Dispatch, Gpu, Shape, Tensor, reference};

use super::{Args, Rate, Record, emit, seeded, time, validate};

pub(super) fn fma_peak(gpu: &Gpu, args: &Args) -> Result<()> {
    let invocations = 64 * 1024;
    let iterations = 4096;
    let out = Tensor::zeros(gpu, Shape::new(1, 1, invocations))?;
    let op = fma::peak(gpu, iterations, &out)?;
    gpu.run([&op])?;
    let got = out.download(gpu)?;
    let probe = [0, 1, 777, invocations - 1];
    let want: Vec<f32> = probe.iter().map(|&i| fma::reference(i as u32, iterations)).collect();
    let got: Vec<f32> = probe.iter().map(|&i| got[i]).collect();
    let error = validate("fma/peak", &got, &want, 1e-3, 1e-4)?;
    let reps = if args.quick { 5 } else { 21 };
    let seconds = time(gpu, std::slice::from_ref(&op), reps)?;
    let flops = (invocations as u64 * u64::from(iterations) * fma::CHAINS * 2) as f64;
    emit(
        gpu,
        args,
        &Record {
            name: "fma/peak",
            shape: format!("{invocations} invocations x {iterations} x 24 chains"),
            seconds,
            rate: Some(Rate::Gflops(flops / seconds / 1e9)),
            reps,
            max_error: error,
        },
    );
    Ok(())
}

/// One convolution shape's kernels, each under its own benchmark name.
struct ConvSuite {
    layer: Conv1d,
    batch: usize,
    frames: usize,
    /// forward, backward_input, backward_weight; `None` where the shape never needs it.
    names: [Option<&'static str>; 3],
}

/// The CAE encoder's shape in training, and the editor's folded decoder (256 -> 146 at half rate,
/// spec §1.9's 240 frames at batch 1), whose forward and input gradient each editing iteration runs.
const CONV_SUITES: [ConvSuite; 2] = [
    ConvSuite {
        layer: Conv1d { c_in: 73, c_out: 256, width: 25 },
        batch: 16,
        frames: 240,
        names: [Some("conv1d/forward"), Some("conv1d/backward_input"), Some("conv1d/backward_weight")],
    },
    ConvSuite {
        layer: Conv1d { c_in: 256, c_out: 146, width: 13 },
        batch: 1,
        frames: 120,
        names: [Some("conv1d/folded_forward"), Some("conv1d/folded_backward_input"), None],
    },
];

/// One kernel of a suite: its dispatches, where it writes, and the reference it must match.
struct ConvCase<'a> {
    name: Option<&'static str>,
    op: [Dispatch; 3],
    result: &'a Tensor,
    reference: Box<dyn Fn() -> Vec<f32> + 'a>,
    atol: f32,
}

pub(super) fn conv(gpu: &Gpu, args: &Args) -> Result<()> {
    for suite in &CONV_SUITES {
        conv_suite(gpu, args, suite)?;
    }
    Ok(())
}

fn conv_suite(gpu: &Gpu, args: &Args, suite: &ConvSuite) -> Result<()> {
    let &ConvSuite { layer, batch, frames, names } = suite;
    if !names.iter().flatten().any(|name| args.wants(name)) {
        return Ok(());
    }
    let input = Shape::new(batch, layer.c_in, frames);
    let output = input.with_channels(layer.c_out);
    let flat = |data: &[f32]| Tensor::from_slice(gpu, Shape::new(1, 1, data.len()), data);
    let x = seeded(input.len(), 1);
    let w = seeded(layer.weight_len(), 2);
    let b = seeded(layer.c_out, 3);
    let dy = seeded(output.len(), 4);
    let (xt, wt, bt) = (Tensor::from_slice(gpu, input, &x)?, flat(&w)?, flat(&b)?);
    let dyt = Tensor::from_slice(gpu, output, &dy)?;
    let (yt, dxt, dwt) = (Tensor::zeros(gpu, output)?, Tensor::zeros(gpu, input)?, flat(&vec![0.0; w.len()])?);
    let shape = format!("{}->{} w{} batch {batch} frames {frames}", layer.c_in, layer.c_out, layer.width);
    let flops = 2.0 * (batch * frames * layer.macs_per_frame()) as f64;
    let reps = if args.quick { 3 } else { 11 };
    // f32 sums of products in another order: the tolerance grows with the number summed.
    let atol = |products: usize| 3e-7 * products as f32;
    let cases = [
        ConvCase {
            name: names[0],
            op: conv1d::forward(gpu, layer, &xt, wt.view(), bt.view(), &yt)?,
            result: &yt,
            reference: Box::new(|| reference::conv1d::forward(layer, batch, frames, &x, &w, &b)),
            atol: atol(layer.c_in * layer.width),
        },
        ConvCase {
            name: names[1],
            op: conv1d::backward_input(gpu, layer, &dyt, wt.view(), &dxt)?,
            result: &dxt,
            reference: Box::new(|| reference::conv1d::backward_input(layer, batch, frames, &dy, &w)),
            atol: atol(layer.c_out * layer.width),
        },
        ConvCase {
            name: names[2],
            op: conv1d::backward_weight(gpu, layer, &xt, &dyt, dwt.view(), false)?,
            result: &dwt,
            reference: Box::new(|| reference::conv1d::backward_weight(layer, batch, frames, &x, &dy)),
            atol: atol(batch * frames),
        },
    ];
    for ConvCase { name, op, result, reference, atol } in cases {
        let Some(name) = name.filter(|name| args.wants(name)) else {
            continue;
        };
        gpu.run(&op)?;
        let error = validate(name, &result.download(gpu)?, &reference(), atol, 1e-4)?;
        let seconds = time(gpu, &op, reps)?;
        emit(
            gpu,
            args,
            &Record {
                name,
                shape: shape.clone(),
                seconds,
                rate: Some(Rate::Gflops(flops / seconds / 1e9)),
                reps,
                max_error: error,
            },
        );
    }
    Ok(())
}
