//! The epochs of a `train` run: the loop with its progress bar and Ctrl-C, and what it writes after
//! each epoch (the checkpoint, the best one, the CSV log and the loss curve).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use manifold_core::Gpu;
use manifold_model::Network;
use manifold_model::trainer::{EpochLog, Trainer};

use super::{beside, progress};

/// Trains until `--epochs`, writing the checkpoint, the best one, the log and the loss curve after
/// every epoch; on Ctrl-C, writes the checkpoint where the run stands and returns false.
pub(super) fn train<N: Network>(
    gpu: &Gpu,
    trainer: &mut Trainer<N>,
    log: &mut Vec<EpochLog>,
    out: &Path,
    epochs: u64,
) -> anyhow::Result<bool> {
    let (title, per_epoch, start) = (trainer.model.title(), trainer.batches_per_epoch(), trainer.position);
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    }
    let total = (epochs.saturating_sub(start.epoch) as usize * per_epoch).saturating_sub(start.batch) as u64;
    let bar = progress::bar(total, "steps");
    let mut epoch_start = Instant::now();
    let mut last_val = f64::NAN;
    while trainer.position.epoch < epochs {
        match trainer.next_batch(gpu)? {
            Some(loss) => {
                bar.inc(1);
                let rate = (trainer.position.batch * trainer.options.batch) as f64
                    / epoch_start.elapsed().as_secs_f64().max(1e-9);
                bar.set_message(format!(
                    "epoch {} · loss {loss:.4} · val {last_val:.4} · {rate:.1} windows/s",
                    trainer.position.epoch + 1
                ));
                if stop.load(Ordering::SeqCst) {
                    save(trainer, gpu, log, out)?;
                    bar.finish_and_clear();
                    println!(
                        "interrupted: wrote {} at epoch {} batch {}; continue with --resume {}",
                        out.display(),
                        trainer.position.epoch + 1,
                        trainer.position.batch,
                        out.display()
                    );
                    return Ok(false);
                }
            }
            None => {
                let entry = trainer.finish_epoch(gpu, epoch_start.elapsed().as_secs_f64())?;
                last_val = entry.validation_loss;
                let line = end_epoch(gpu, trainer, log, entry, out, &title)?;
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
    Ok(true)
}

/// Logs the epoch `entry` ends and writes the checkpoint, the best one where it is best, the CSV
/// log and the loss curve; returns the epoch's line for the terminal.
fn end_epoch<N: Network>(
    gpu: &Gpu,
    trainer: &Trainer<N>,
    log: &mut Vec<EpochLog>,
    entry: EpochLog,
    out: &Path,
    title: &str,
) -> anyhow::Result<String> {
    let best = is_best(log, &entry);
    log.push(entry);
    save(trainer, gpu, log, out)?;
    if best {
        save(trainer, gpu, log, &beside(out, ".best.safetensors"))?;
    }
    write_log(out, log, title)?;
    let lr = entry.lr.map_or(String::new(), |lr| format!("  lr {lr:.2e}"));
    Ok(format!(
        "epoch {:>3}  loss {:.5}  validation {:.5}{lr}  {:.1} s{}",
        entry.epoch,
        entry.train_loss,
        entry.validation_loss,
        entry.seconds,
        if best { "  (best so far)" } else { "" }
    ))
}

/// What a finished run wrote, and which epoch was best by validation.
pub(super) fn report(out: &Path, log: &[EpochLog]) {
    let best_path = beside(out, ".best.safetensors");
    println!(
        "wrote {}, {} and {}",
        out.display(),
        beside(out, ".loss.png").display(),
        beside(out, ".log.csv").display()
    );
    let best = log
        .iter()
        .filter(|l| l.validation_loss.is_finite())
        .min_by(|a, b| a.validation_loss.total_cmp(&b.validation_loss));
    match best {
        Some(b) if best_path.is_file() => {
            println!("best validation {:.5} at epoch {}: {}", b.validation_loss, b.epoch, best_path.display())
        }
        // A resumed run whose best epoch came before it, under another name, and was not beaten.
        Some(b) => println!(
            "best validation {:.5} at epoch {}, before this run resumed; no epoch since beat it, so {} was not written",
            b.validation_loss,
            b.epoch,
            best_path.display()
        ),
        None => println!("no validation windows, so no best checkpoint beside the last"),
    }
}

/// Whether `entry` is the lowest finite validation loss of the run so far (ties go to the earlier
/// epoch), so that `NAME.best.safetensors` is the checkpoint to use when validation swings.
pub(super) fn is_best(log: &[EpochLog], entry: &EpochLog) -> bool {
    entry.validation_loss.is_finite()
        && log.iter().all(|l| !l.validation_loss.is_finite() || entry.validation_loss < l.validation_loss)
}

/// Writes the checkpoint atomically; when that fails (a full disk, a file-size limit), the error
/// says that the previous checkpoint is still there and how to go on from it.
pub(super) fn save<N: Network>(trainer: &Trainer<N>, gpu: &Gpu, log: &[EpochLog], out: &Path) -> anyhow::Result<()> {
    trainer.checkpoint(gpu, log)?.write(out).with_context(|| {
        let path = out.display();
        if out.exists() {
            format!("could not write the checkpoint {path}; the previous one there is intact: make room and continue with --resume {path}")
        } else {
            format!("could not write the checkpoint {path}, and nothing was written there: make room and run again")
        }
    })
}

/// The per-epoch CSV log and the loss-curve PNG beside the checkpoint.
fn write_log(out: &Path, log: &[EpochLog], title: &str) -> anyhow::Result<()> {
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
    if log.iter().any(|l| l.train_loss > 0.0)
        && manifold_view::plot::loss_curve(&png, title, &series)? == manifold_view::plot::Labels::Missing
    {
        static TOLD: std::sync::Once = std::sync::Once::new();
        TOLD.call_once(|| {
            eprintln!(
                "note: {} is drawn without its title, axis labels and legend: no TrueType font was found; set \
                 MANIFOLD_FONT to a .ttf file (e.g. DejaVuSans.ttf from fonts-dejavu-core) to have them",
                png.display()
            )
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(epoch: u64, validation_loss: f64) -> EpochLog {
        EpochLog { epoch, step: epoch * 10, train_loss: 0.1, validation_loss, seconds: 1.0, lr: Some(1e-3) }
    }

    /// The swinging run of the README (validation 0.0120, 0.0066, 0.0076, 0.0051, 0.0065, 0.0121):
    /// the best checkpoint is written at epochs 1, 2 and 4 only; no validation is never best.
    #[test]
    fn the_best_epoch_is_the_lowest_finite_validation_so_far() {
        let losses = [0.0120, 0.0066, 0.0076, 0.0051, 0.0065, 0.0121, 0.0051];
        let mut log = Vec::new();
        let mut written = Vec::new();
        for (k, v) in losses.into_iter().enumerate() {
            let e = entry(k as u64 + 1, v);
            if is_best(&log, &e) {
                written.push(e.epoch);
            }
            log.push(e);
        }
        assert_eq!(written, [1, 2, 4]);
        assert!(!is_best(&[], &entry(1, f64::NAN)));
        assert!(is_best(&[entry(1, f64::NAN)], &entry(2, 0.5)));
    }
}
