//! `manifold bench`: each kernel is validated once against its CPU reference, then timed with the
//! clock stopped only after the GPU has finished. `--json` prints one object per line.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use manifold_core::ops::adam::Adam;
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::fma;
use manifold_core::{Dispatch, Gpu, Part, Seed, Shape, Tensor, reference};
use manifold_model::autoencoder::step_seeds;
use manifold_model::autoencoder::{DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};
use manifold_model::net::{Stores, Task};
use manifold_model::reference::Weights;
use manifold_model::{Autoencoder, AutoencoderConfig, Footstepper, Regressor, TrainGraph};
use serde_json::json;

#[derive(clap::Args)]
pub struct Args {
    /// One JSON object per line instead of a table.
    #[arg(long)]
    json: bool,
    /// Fewer repetitions and no batch-64 training step, every kernel still validated (65 s on a
    /// slow 2-core machine's Mesa 25 lavapipe).
    #[arg(long)]
    quick: bool,
    /// Run only the benchmarks whose name contains this (e.g. `conv1d`, `cae`).
    #[arg(long)]
    filter: Option<String>,
}

impl Args {
    fn wants(&self, name: &str) -> bool {
        self.filter.as_ref().is_none_or(|f| name.contains(f.as_str()))
    }
}

enum Rate {
    Gflops(f64),
    WindowsPerSecond(f64),
    IterationsPerSecond(f64),
}

struct Record {
    name: &'static str,
    shape: String,
    /// Seconds per repetition.
    seconds: f64,
    rate: Option<Rate>,
    reps: u32,
    /// Largest deviation from the reference in the validation run.
    max_error: f64,
}

fn emit(gpu: &Gpu, args: &Args, r: &Record) {
    if args.json {
        let mut line = json!({
            "name": r.name,
            "shape": r.shape,
            "seconds": r.seconds,
            "reps": r.reps,
            "max_error": r.max_error,
            "adapter": gpu.adapter_name(),
            "driver": gpu.driver(),
        });
        match r.rate {
            Some(Rate::Gflops(g)) => line["gflops"] = json!(g),
            Some(Rate::WindowsPerSecond(w)) => line["windows_per_s"] = json!(w),
            Some(Rate::IterationsPerSecond(i)) => line["iterations_per_s"] = json!(i),
            None => {}
        }
        println!("{line}");
    } else {
        let rate = match r.rate {
            Some(Rate::Gflops(g)) => format!("{g:8.2} GFLOP/s"),
            Some(Rate::WindowsPerSecond(w)) => format!("{w:8.2} windows/s"),
            Some(Rate::IterationsPerSecond(i)) => format!("{i:8.2} it/s"),
            None => String::new(),
        };
        println!("{:<24} {:<34} {:>10.4} s {rate:>18}   max error {:.1e}", r.name, r.shape, r.seconds, r.max_error);
    }
}

fn max_error(got: &[f32], want: &[f32]) -> f64 {
    got.iter().zip(want).map(|(g, w)| f64::from((g - w).abs())).fold(0.0, f64::max)
}

/// NaN is never within.
fn within(got: f32, want: f32, atol: f32, rtol: f32) -> bool {
    (got - want).abs() <= atol + want.abs() * rtol
}

/// Fails unless every element is within `atol + |want| * rtol`.
fn validate(what: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32) -> Result<f64> {
    if got.len() != want.len() {
        bail!("{what}: {} values against the reference's {}", got.len(), want.len());
    }
    if let Some((i, (g, w))) = got.iter().zip(want).enumerate().find(|(_, (g, w))| !within(**g, **w, atol, rtol)) {
        bail!("{what} disagrees with its CPU reference at [{i}]: GPU {g}, reference {w}; not timing it");
    }
    Ok(max_error(got, want))
}

/// Median seconds of `reps` timed runs, each submitted and waited for, after one warm-up run.
/// The median, because a shared 2-core machine has outliers both ways.
fn time(gpu: &Gpu, dispatches: &[Dispatch], reps: u32) -> Result<f64> {
    gpu.run(dispatches)?; // warm: compiled, caches touched
    median_of(reps, || gpu.run(dispatches).map_err(Into::into))
}

fn median_of(reps: u32, mut run: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut seconds = Vec::new();
    for _ in 0..reps.max(1) {
        let start = Instant::now();
        run()?;
        seconds.push(start.elapsed().as_secs_f64());
    }
    seconds.sort_by(f64::total_cmp);
    Ok(seconds[seconds.len() / 2])
}

fn seeded(len: usize, seed: u64) -> Vec<f32> {
    (0..len).map(|i| manifold_core::rng::uniform(i as u32, Seed(seed)) * 2.0 - 1.0).collect()
}

pub fn run(args: &Args) -> Result<()> {
    let gpu = Gpu::new().context("opening the GPU for the benchmarks")?;
    eprintln!("benchmarking on {} ({})", gpu.adapter_name(), gpu.driver());
    if args.wants("fma/peak") {
        fma_peak(&gpu, args)?;
    }
    conv(&gpu, args)?;
    if args.wants("cae/") {
        // Batch 64 measures no more than batch 16 does on lavapipe, and takes minutes on a slow machine.
        let batches: &[usize] = if args.quick { &[1, 16] } else { &[1, 16, 64] };
        for &batch in batches {
            train_step(&gpu, args, batch)?;
        }
    }
    if args.wants("regressor/") || args.wants("footstepper/") {
        other_steps(&gpu, args)?;
    }
    if args.wants("editor/iterations") {
        editor_iterations(&gpu, args)?;
    }
    if args.wants("synth/60s") {
        synth_60s(&gpu, args)?;
    }
    if args.wants("style/transfer") {
        style_transfer(&gpu, args)?;
    }
    if args.wants("search/query") {
        search_query(&gpu, args)?;
    }
    Ok(())
}

/// A style transfer between two synthetic walks of 240 frames (a brisk one in the style of a slow
/// one), 250 + 100 iterations (25 + 10 with --quick) through a 2016 CAE of the released shape.
fn style_transfer(gpu: &Gpu, args: &Args) -> Result<()> {
    use manifold_motion::{features, synth};
    let model = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(1))?;
    let decoder = manifold_editor::Decoder::of(gpu, &model)?.fold();
    let channels = manifold_motion::layout::CHANNELS;
    let clip = |speed: f32, period: f32| {
        let w = synth::walk(synth::Gait { seconds: 4.0, period, ..synth::Gait::walk(speed, 0.0) });
        let mut f = features::extract(&w.motion, features::Quirks::Corrected).data;
        f.truncate(240 * channels);
        f
    };
    let (content, style) = (clip(20.0, 1.0), clip(10.0, 1.4));
    // The two clips' own normalisation, as a dataset of them would have.
    let both = [content.as_slice(), style.as_slice()].concat();
    let frames = both.len() / channels;
    let mean: Vec<f32> =
        (0..channels).map(|c| (0..frames).map(|t| both[t * channels + c]).sum::<f32>() / frames as f32).collect();
    let std: Vec<f32> = (0..channels)
        .map(|c| {
            let var = (0..frames).map(|t| (both[t * channels + c] - mean[c]).powi(2)).sum::<f32>() / frames as f32;
            var.sqrt().max(0.1)
        })
        .collect();
    let checkpoint = manifold_model::Checkpoint { mean, std, ..Default::default() };
    let manifold = manifold_model::manifold::Manifold { model, checkpoint };
    let (iterations, constraint_iterations) = if args.quick { (25, 10) } else { (250, 100) };
    let options = manifold_editor::style::Options {
        iterations,
        constraint_iterations,
        ..manifold_editor::style::Options::default()
    };
    let reps = if args.quick { 1 } else { 3 };
    let mut transfer = None;
    let seconds = median_of(reps, || {
        transfer = Some(manifold_editor::style::transfer(gpu, &manifold, &decoder, &content, &style, options)?);
        Ok(())
    })?;
    let t = transfer.context("no transfer ran")?;
    if t.gram_distance.partial_cmp(&t.content_gram_distance) != Some(std::cmp::Ordering::Less) {
        bail!(
            "style/transfer: the result's Gram distance {} is not below the content's {}",
            t.gram_distance,
            t.content_gram_distance
        );
    }
    emit(
        gpu,
        args,
        &Record {
            name: "style/transfer",
            shape: format!("240 frames, {iterations} + {constraint_iterations} it"),
            seconds,
            rate: Some(Rate::IterationsPerSecond((iterations + constraint_iterations) as f64 / seconds)),
            reps,
            max_error: 0.0,
        },
    );
    Ok(())
}

/// One query against 10⁵ windows of 512-value descriptors (10⁴ with --quick); checked against a
/// plain scan of the same descriptors.
fn search_query(gpu: &Gpu, args: &Args) -> Result<()> {
    use manifold_model::search::Index;
    let (windows, dim) = (if args.quick { 10_000 } else { 100_000 }, 512);
    let raw = seeded(windows * dim, 11);
    let index = Index::new(dim, raw, vec![0; windows], (0..windows as u32).collect(), vec!["bench".into()]);
    let query = seeded(dim, 12);
    let reps = if args.quick { 5 } else { 21 };
    let mut best = Vec::new();
    let seconds = median_of(reps, || {
        best = index.nearest(&query, 5);
        Ok(())
    })?;
    let z: Vec<f32> = query.iter().enumerate().map(|(d, &v)| (v - index.mean[d]) / index.std[d]).collect();
    let plain = index
        .descriptors
        .chunks_exact(dim)
        .map(|row| row.iter().zip(&z).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt())
        .fold(f32::INFINITY, f32::min);
    let error = (f64::from(best.first().map_or(f32::NAN, |m| m.distance)) - f64::from(plain)).abs();
    emit(
        gpu,
        args,
        &Record {
            name: "search/query",
            shape: format!("k 5 over {windows} windows × {dim}"),
            seconds,
            rate: None,
            reps,
            max_error: error,
        },
    );
    Ok(())
}

/// 250 editing iterations (50 with --quick, reported per 250) at batch 1 and 240 frames with the
/// three synthesis terms, on a 2016 CAE of the released shape; the gradient is first held to the
/// composed CPU reference.
fn editor_iterations(gpu: &Gpu, args: &Args) -> Result<()> {
    use manifold_editor::{Cost, Decoder, EDIT_ADAM, EditGraph, Statistics, Term, cost, reference};
    use manifold_motion::features::Quirks;
    let (frames, channels) = (240, manifold_motion::layout::CHANNELS);
    let model = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(1))?;
    let decoder = Decoder::of(gpu, &model)?;
    let folded = decoder.fold();
    let mean: Vec<f32> = seeded(channels, 2).iter().map(|v| 4.0 * v).collect();
    let std = vec![1.0f32; channels];
    let h: Vec<f32> = seeded(256 * frames / 2, 3).iter().map(|v| v.abs()).collect();
    let contacts: Vec<f32> = seeded(4 * frames, 4).iter().map(|&v| f32::from(u8::from(v > 0.0))).collect();
    let target: Vec<f32> = seeded(3 * frames, 5).iter().map(|v| 0.1 * v).collect();
    let terms = vec![
        Term::FootSliding { contacts },
        Term::BoneLengths { lengths: cost::canonical_lengths() },
        Term::Trajectory { target },
    ];
    let c = Cost::of(terms, Quirks::Corrected);
    let mut graph = EditGraph::new(gpu, &folded, Statistics { mean: &mean, std: &std }, &h, frames, &c, EDIT_ADAM)?;
    let (_, want) = reference::cost(&decoder, &mean, &std, &h, frames, &c);
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let error = validate("editor gradient dCost/dH", &graph.gradient(gpu)?, &want, 1e-4 * scale, 2e-3)?;
    let iterations = if args.quick { 50 } else { 250 };
    let reps = if args.quick { 1 } else { 3 };
    graph.reserve(gpu, iterations * (reps as usize + 1))?;
    graph.run(gpu, iterations, 0)?; // warm
    let seconds = median_of(reps, || graph.run(gpu, iterations, 0).map(|_| ()).map_err(Into::into))?;
    let per_250 = seconds * 250.0 / iterations as f64;
    emit(
        gpu,
        args,
        &Record {
            name: "editor/iterations",
            shape: format!("250 it, 1×{frames} frames, 3 terms ({} dispatches/it)", graph.dispatches_per_iteration()),
            seconds: per_250,
            rate: Some(Rate::IterationsPerSecond(250.0 / per_250)),
            reps,
            max_error: error / f64::from(scale.max(1e-30)),
        },
    );
    Ok(())
}

/// A 60-second straight path end to end through randomly initialised networks of the released
/// shapes (timing does not depend on the weights): footsteps, synthesis, constraints, IK.
fn synth_60s(gpu: &Gpu, args: &Args) -> Result<()> {
    use manifold_motion::path::{self, Preset};
    let cae = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(1))?;
    let channels = manifold_motion::layout::CHANNELS;
    let mut mean = vec![0.0f32; channels];
    mean[manifold_motion::layout::joint(1).start + 1] = 17.0;
    let models = manifold_editor::synthesis::Models {
        regressor: Regressor::new(gpu, cae, Seed(2))?,
        stepper: Footstepper::new(gpu, Seed(3))?,
        stepper_mean: mean.clone(),
        stepper_std: vec![1.0; channels],
        mean,
        std: vec![1.0; channels],
        cm: 5.644,
        quirks: manifold_motion::features::Quirks::Corrected,
        proportions: manifold_motion::retarget::Proportions::Source,
        speed_range: None,
        captures_skating_ratio: None,
    };
    let trajectory = path::trajectory(&Preset::Straight.path(1.3, 60.0), 1.3, None, 60.0, models.cm);
    let iterations = if args.quick { 10 } else { 250 };
    let start = Instant::now();
    let out = manifold_editor::synthesis::synthesise(gpu, &models, &trajectory, Default::default(), iterations)?;
    let clock = Instant::now();
    let target = manifold_motion::clip::Target::canonical();
    manifold_motion::clip::to_motion(&out.after, 1.0 / 60.0, trajectory.placement, &target)?;
    let ik = clock.elapsed().as_secs_f64();
    let total = start.elapsed().as_secs_f64();
    let s = out.stages;
    if args.json {
        println!(
            "{}",
            json!({
                "name": "synth/60s", "shape": format!("{} frames, {iterations} iterations", trajectory.frames),
                "seconds": total, "reps": 1, "footsteps_s": s.footsteps, "synthesis_s": s.synthesis,
                "constraints_s": s.constraints, "ik_s": ik,
                "adapter": gpu.adapter_name(), "driver": gpu.driver(),
            })
        );
    } else {
        println!(
            "{:<24} {:<34} {:>10.4} s   footsteps {:.2} s, synthesis {:.2} s, constraints {:.2} s, IK {:.2} s",
            "synth/60s",
            format!("{} frames, {iterations} iterations", trajectory.frames),
            total,
            s.footsteps,
            s.synthesis,
            s.constraints,
            ik
        );
    }
    Ok(())
}

/// The trajectory network's step (through the frozen decoder) and the foot-contact network's, at
/// batch 16 of 240 frames. Checked: the first loss equals the MSE of the step's own output against
/// its target.
fn other_steps(gpu: &Gpu, args: &Args) -> Result<()> {
    let (batch, frames, seed) = (16, 240, Seed(7));
    let cae = Autoencoder::new(gpu, AutoencoderConfig::default(), seed)?;
    let regressor = Regressor::new(gpu, cae, seed)?;
    let footstepper = Footstepper::new(gpu, seed)?;
    let cases = [
        (
            "regressor/train_step",
            "7->64 w45->128 w25->256 w15 + frozen decoder 256->73 w25",
            regressor.training_layers(),
            regressor.stores(),
            regressor.objective(),
            (7, 73),
        ),
        (
            "footstepper/train_step",
            "3->64 w65->5 w45",
            footstepper.layers.clone(),
            Stores::own(&footstepper.store),
            footstepper.objective(),
            (3, 5),
        ),
    ];
    for (name, what, layers, stores, objective, (inputs, outputs)) in cases {
        if !args.wants(name) {
            continue;
        }
        let shape = Shape::new(batch, inputs, frames);
        let task = Task { layers: &layers, stores, target: Some(outputs), objective: &objective };
        let mut step = TrainGraph::new(gpu, task, shape, Adam::default(), seed)?;
        let (x, target) = (seeded(shape.len(), 5), seeded(batch * outputs * frames, 6));
        step.input().upload(gpu, &x)?;
        step.target().context("a separate target")?.upload(gpu, &target)?;
        let losses = step.step(gpu, true)?.context("the first step returns its loss")?;
        let mse = reference::mse::forward(1.0, &step.output().download(gpu)?, &target);
        let error = validate(name, &[losses[0]], &[mse], 0.0, 1e-4)?;
        let reps = if args.quick { 1 } else { 9 };
        let seconds = median_of(reps, || {
            step.step(gpu, false)?;
            gpu.wait().map_err(Into::into)
        })?;
        emit(
            gpu,
            args,
            &Record {
                name,
                shape: format!("{what} batch {batch} frames {frames}"),
                seconds,
                rate: Some(Rate::WindowsPerSecond(batch as f64 / seconds)),
                reps,
                max_error: error,
            },
        );
    }
    Ok(())
}

fn fma_peak(gpu: &Gpu, args: &Args) -> Result<()> {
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

fn conv(gpu: &Gpu, args: &Args) -> Result<()> {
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

fn train_step(gpu: &Gpu, args: &Args, batch: usize) -> Result<()> {
    let config = AutoencoderConfig::default();
    let shape = Shape::new(batch, config.channels, 240);
    let seed = Seed(7);
    let started = Instant::now();
    let model = Autoencoder::new(gpu, config, seed)?;
    let mut step = model.train_step(gpu, shape, Adam::default(), seed)?;
    let x = seeded(shape.len(), 5);
    step.input().upload(gpu, &x)?;
    let weights = weights_of(gpu, &model)?;
    let first = Instant::now();
    let losses = step.step(gpu, true)?.context("the first step returns its loss")?;
    let first_seconds = started.elapsed().as_secs_f64();
    let first_step_only = first.elapsed().as_secs_f64();
    let error = first_step_error(gpu, &step, &weights, &x, losses[0], seed)?;
    if batch == 1 {
        emit(
            gpu,
            args,
            &Record {
                name: "cae/first_step",
                shape: "73->256->73 w25 batch 1 frames 240, model build and pipeline compiles included".into(),
                seconds: first_seconds,
                rate: None,
                reps: 1,
                max_error: error,
            },
        );
        eprintln!("first step alone: {first_step_only:.2} s");
    }
    let reps = match (args.quick, batch) {
        (true, 1) => 3,
        (true, _) => 1,
        (false, 64) => 3,
        (false, _) => 9,
    };
    let seconds = median_of(reps, || {
        step.step(gpu, false)?;
        gpu.wait().map_err(Into::into)
    })?;
    let losses = step.step(gpu, true)?.context("the last step returns its loss")?;
    if !losses.iter().all(|l| l.is_finite()) {
        bail!("cae/train_step: loss {losses:?} after {} steps", step.steps());
    }
    emit(
        gpu,
        args,
        &Record {
            name: "cae/train_step",
            shape: format!("73->256->73 w25 batch {batch} frames 240"),
            seconds,
            rate: Some(Rate::WindowsPerSecond(batch as f64 / seconds)),
            reps,
            max_error: error,
        },
    );
    Ok(())
}

/// The model's four weight tensors as the CPU reference takes them.
fn weights_of(gpu: &Gpu, model: &Autoencoder) -> Result<Weights> {
    let get = |name| model.store.download(gpu, Part::Value, name);
    Ok(Weights {
        encoder_weight: get(ENCODER_WEIGHT)?,
        encoder_bias: get(ENCODER_BIAS)?,
        decoder_weight: get(DECODER_WEIGHT)?,
        decoder_bias: get(DECODER_BIAS)?,
    })
}

/// The first step checked: the first item of the batch `x` against the reference forward pass at
/// `weights` (the masks depend on the element index, so item 0 of any batch is item 0 of a batch of
/// one), and its `loss` against the mean squared error of the GPU's own output. The larger error.
fn first_step_error(gpu: &Gpu, step: &TrainGraph, weights: &Weights, x: &[f32], loss: f32, seed: Seed) -> Result<f64> {
    let config = AutoencoderConfig::default();
    let frames = step.output().shape().frames;
    let item = config.channels * frames;
    let y = step.output().download(gpu)?;
    let want = manifold_model::reference::forward(config, weights, 1, frames, &x[..item], step_seeds(seed, 1));
    let error = validate("cae/train_step output", &y[..item], &want.y, 1e-4, 1e-3)?;
    let mse = reference::mse::forward(1.0, &y, x);
    Ok(error.max(validate("cae/train_step loss", &[loss], &[mse], 0.0, 1e-4)?))
}
