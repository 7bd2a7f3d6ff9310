//! The benchmarks of what the editor does: an editing iteration, a style transfer, a search query
//! and a minute of synthesis.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use manifold_core::{Gpu, Seed};
use manifold_model::{Autoencoder, AutoencoderConfig, Footstepper, Regressor};
use serde_json::json;

use super::{Args, Rate, Record, emit, median_of, seeded, validate};

/// A style transfer between two synthetic walks of 240 frames (a brisk one in the style of a slow
/// one), 250 + 100 iterations (25 + 10 with --quick) through a 2016 CAE of the released shape.
pub(super) fn style_transfer(gpu: &Gpu, args: &Args) -> Result<()> {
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
pub(super) fn search_query(gpu: &Gpu, args: &Args) -> Result<()> {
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
pub(super) fn editor_iterations(gpu: &Gpu, args: &Args) -> Result<()> {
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
pub(super) fn synth_60s(gpu: &Gpu, args: &Args) -> Result<()> {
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
