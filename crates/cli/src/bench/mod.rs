//! `manifold bench`: each kernel is validated once against its CPU reference, then timed with the
//! clock stopped only after the GPU has finished. `--json` prints one object per line.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use manifold_core::{Dispatch, Gpu, Seed};
use serde_json::json;

mod editing;
mod kernels;
mod training;

use editing::{editor_iterations, search_query, style_transfer, synth_60s};
use kernels::{conv, fma_peak};
use training::{other_steps, train_step};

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
