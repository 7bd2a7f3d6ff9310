//! The training-step benchmarks: the CAE's at batch 1, 16 and 64 (its first step checked against the
//! reference), and the other networks' steps.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use manifold_core::ops::adam::Adam;
use manifold_core::{Gpu, Part, Seed, Shape, reference};
use manifold_model::autoencoder::step_seeds;
use manifold_model::autoencoder::{DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};
use manifold_model::net::{Stores, Task};
use manifold_model::reference::Weights;
use manifold_model::{Autoencoder, AutoencoderConfig, Footstepper, Regressor, TrainGraph};

use super::{Args, Rate, Record, emit, median_of, seeded, validate};

/// The trajectory network's step (through the frozen decoder) and the foot-contact network's, at
/// batch 16 of 240 frames. Checked: the first loss equals the MSE of the step's own output against
/// its target.
pub(super) fn other_steps(gpu: &Gpu, args: &Args) -> Result<()> {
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

pub(super) fn train_step(gpu: &Gpu, args: &Args, batch: usize) -> Result<()> {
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
    let error = first_step_error(gpu, config, &step, &weights, &x, losses[0], seed)?;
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

/// The first step of a model of `config` checked: the first item of the batch `x` against the
/// reference forward pass at `weights`, the model's before the step (the masks depend on the element
/// index, so item 0 of any batch is item 0 of a batch of one), and its `loss` against the mean
/// squared error of the GPU's own output. The larger error.
fn first_step_error(
    gpu: &Gpu,
    config: AutoencoderConfig,
    step: &TrainGraph,
    weights: &Weights,
    x: &[f32],
    loss: f32,
    seed: Seed,
) -> Result<f64> {
    let frames = step.output().shape().frames;
    let item = config.channels * frames;
    let y = step.output().download(gpu)?;
    let want = manifold_model::reference::forward(config, weights, 1, frames, &x[..item], step_seeds(seed, 1));
    let error = validate("cae/train_step output", &y[..item], &want.y, 1e-4, 1e-3)?;
    let mse = reference::mse::forward(1.0, &y, x);
    Ok(error.max(validate("cae/train_step loss", &[loss], &[mse], 0.0, 1e-4)?))
}
