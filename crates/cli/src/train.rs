//! `train`: learn a motion manifold. With no arguments it trains the 2016 autoencoder on the embedded
//! synthetic locomotion set for a short run and writes `cae.safetensors` with its loss curve.

#[path = "progress.rs"]
mod progress;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use manifold_core::Gpu;
use manifold_model::Checkpoint;
use manifold_model::trainer::{EpochLog, TrainOptions, Trainer};
use manifold_motion::dataset::{self, Dataset, PrepareOptions};

#[derive(Parser)]
#[command(name = "train", version, about = "Train Manifold's networks on a dataset from `manifold prepare`")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The convolutional autoencoder: the motion manifold itself.
    Cae(Args),
    /// The trajectory network Υ through the frozen CAE decoder (not implemented yet).
    Regressor(Args),
    /// The foot-contact network Γ (not implemented yet).
    Footstepper(Args),
}

#[derive(clap::Args, Clone)]
struct Args {
    /// A dataset from `manifold prepare`; without it, the embedded synthetic locomotion set.
    #[arg(long)]
    data: Option<PathBuf>,
    /// The checkpoint to write after every epoch (atomically); the loss curve and log go beside it.
    #[arg(long, default_value = "cae.safetensors")]
    out: PathBuf,
    #[arg(long, default_value_t = 25)]
    epochs: u64,
    #[arg(long, default_value_t = 16)]
    batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// 2016 (the SIGGRAPH 2016 CAE) or 2015 (the three-layer CAE; not implemented yet).
    #[arg(long, default_value = "2016")]
    arch: String,
    /// Continue from this checkpoint: the loss sequence is the one an uninterrupted run gives.
    #[arg(long)]
    resume: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let result = match Cli::parse().command {
        None => {
            let args = Args {
                data: None,
                out: "cae.safetensors".into(),
                epochs: 30,
                batch: 8,
                lr: 1e-3,
                seed: 1,
                arch: "2016".into(),
                resume: None,
            };
            println!("train: no arguments, so the 2016 CAE on the embedded synthetic walks for {} epochs", args.epochs);
            cae(&args)
        }
        Some(Command::Cae(args)) => cae(&args),
        Some(Command::Regressor(_)) => {
            Err(anyhow::anyhow!("train regressor is not implemented yet (issue 4); train cae is"))
        }
        Some(Command::Footstepper(_)) => {
            Err(anyhow::anyhow!("train footstepper is not implemented yet (issue 4); train cae is"))
        }
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "cae".into());
    out.with_file_name(format!("{stem}{suffix}"))
}

fn cae(args: &Args) -> anyhow::Result<()> {
    if args.arch != "2016" {
        bail!(
            "--arch {}: only the 2016 autoencoder trains so far; the 2015 configuration is issue 4's next part",
            args.arch
        );
    }
    if args.batch == 0 || !(args.lr > 0.0 && args.lr.is_finite()) {
        bail!("--batch must be at least 1 and --lr a positive number");
    }
    let data: Dataset = match &args.data {
        Some(path) => dataset::read(path)?,
        None => dataset::synthetic(&PrepareOptions::default()),
    };
    let gpu = Gpu::new()?;
    let options = TrainOptions { epochs: args.epochs, batch: args.batch, lr: args.lr, seed: args.seed };
    let resumed = match &args.resume {
        Some(path) => {
            let checkpoint = Checkpoint::read(path)?;
            if checkpoint.mean != data.mean || checkpoint.std != data.std {
                bail!("{}: this checkpoint was trained on another dataset (its normalisation differs)", path.display());
            }
            Some((checkpoint, path.clone()))
        }
        None => None,
    };
    let mut trainer = Trainer::new(&gpu, &data, options, resumed.as_ref().map(|(c, p)| (c, p.as_path())))?;
    let mut log: Vec<EpochLog> = resumed.as_ref().map(|(c, _)| EpochLog::history(c)).unwrap_or_default();
    let per_epoch = trainer.batches_per_epoch();
    let start = trainer.position;
    println!(
        "{} training and {} validation windows, batch {}, {} steps per epoch, lr {:e}, seed {}{}",
        trainer.train_windows(),
        trainer.validation_windows(),
        trainer.options.batch,
        per_epoch,
        trainer.options.lr,
        trainer.options.seed,
        if args.resume.is_some() {
            format!(", resuming at epoch {} batch {}", start.epoch + 1, start.batch)
        } else {
            String::new()
        }
    );

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    }
    let total = (args.epochs.saturating_sub(start.epoch) as usize * per_epoch).saturating_sub(start.batch) as u64;
    let bar = progress::bar(total, "steps");
    let mut epoch_start = Instant::now();
    let mut last_val = f64::NAN;
    while trainer.position.epoch < args.epochs {
        match trainer.next_batch(&gpu)? {
            Some(loss) => {
                bar.inc(1);
                let rate = (trainer.position.batch * trainer.options.batch) as f64
                    / epoch_start.elapsed().as_secs_f64().max(1e-9);
                bar.set_message(format!(
                    "epoch {} · loss {loss:.4} · val {last_val:.4} · {rate:.1} windows/s",
                    trainer.position.epoch + 1
                ));
                if stop.load(Ordering::SeqCst) {
                    trainer.checkpoint(&gpu, &log)?.write(&args.out)?;
                    bar.finish_and_clear();
                    println!(
                        "interrupted: wrote {} at epoch {} batch {}; continue with --resume {}",
                        args.out.display(),
                        trainer.position.epoch + 1,
                        trainer.position.batch,
                        args.out.display()
                    );
                    return Ok(());
                }
            }
            None => {
                let entry = trainer.finish_epoch(&gpu, epoch_start.elapsed().as_secs_f64())?;
                last_val = entry.validation_loss;
                log.push(entry);
                trainer.checkpoint(&gpu, &log)?.write(&args.out)?;
                write_log(&args.out, &log)?;
                let line = format!(
                    "epoch {:>3}  loss {:.5}  validation {:.5}  {:.1} s",
                    entry.epoch, entry.train_loss, entry.validation_loss, entry.seconds
                );
                // A hidden bar (output not a terminal) drops its println.
                if bar.is_hidden() {
                    println!("{line}")
                } else {
                    bar.println(line)
                }
                epoch_start = Instant::now();
            }
        }
    }
    bar.finish_and_clear();
    println!(
        "wrote {}, {} and {}",
        args.out.display(),
        beside(&args.out, ".loss.png").display(),
        beside(&args.out, ".log.csv").display()
    );
    Ok(())
}

/// The per-epoch CSV log and the loss-curve PNG beside the checkpoint.
fn write_log(out: &Path, log: &[EpochLog]) -> anyhow::Result<()> {
    let mut csv = format!("{}\n", EpochLog::CSV_HEADER);
    for entry in log {
        csv.push_str(&entry.csv());
        csv.push('\n');
    }
    let path = beside(out, ".log.csv");
    manifold_motion::fsutil::write_atomic(&path, csv.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    let train: Vec<f64> = log.iter().map(|l| l.train_loss).collect();
    let validation: Vec<f64> = log.iter().map(|l| l.validation_loss).collect();
    let series = [
        manifold_view::plot::Series { name: "training (with dropout)", values: &train },
        manifold_view::plot::Series { name: "validation", values: &validation },
    ];
    let png = beside(out, ".loss.png");
    if log.iter().any(|l| l.train_loss > 0.0) {
        manifold_view::plot::loss_curve(&png, "2016 CAE: reconstruction MSE (normalised)", &series)?;
    }
    Ok(())
}
