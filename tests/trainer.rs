//! Training the 2016 CAE: a resumed run repeats the uninterrupted one bit for bit, real data lowers
//! the validation loss, and a diverging run stops with an error that says what to do.

mod common;

use common::{gpu, shared_file};
use manifold_model::Checkpoint;
use manifold_model::trainer::{TrainOptions, Trainer};
use manifold_motion::dataset::{self, Dataset, PrepareOptions};

/// The first `train` training and `validation` validation windows of `data`.
fn subset(data: &Dataset, train: usize, validation: usize) -> Dataset {
    let mut out = Dataset {
        windows: Vec::new(),
        window_file: Vec::new(),
        window_start: Vec::new(),
        window_mirrored: Vec::new(),
        window_split: Vec::new(),
        ..data.clone()
    };
    let (mut t, mut v) = (0, 0);
    for n in 0..data.len() {
        let split = data.window_split[n];
        let keep = if split == 0 { t < train } else { v < validation };
        if keep {
            out.windows.extend_from_slice(data.window(n));
            out.window_file.push(data.window_file[n]);
            out.window_start.push(data.window_start[n]);
            out.window_mirrored.push(data.window_mirrored[n]);
            out.window_split.push(split);
            if split == 0 { t += 1 } else { v += 1 }
        }
    }
    out
}

fn run(trainer: &mut Trainer, until_epoch: u64, stop_at: Option<(u64, usize)>) -> Vec<u32> {
    let gpu = gpu();
    let mut losses = Vec::new();
    while trainer.position.epoch < until_epoch {
        if stop_at == Some((trainer.position.epoch, trainer.position.batch)) {
            break;
        }
        match trainer.next_batch(gpu).unwrap() {
            Some(loss) => losses.push(loss.to_bits()),
            None => {
                trainer.finish_epoch(gpu, 0.0).unwrap();
            }
        }
    }
    losses
}

#[test]
fn a_resumed_run_repeats_the_uninterrupted_one_bit_for_bit() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 12, 3);
    let options = TrainOptions { epochs: 3, batch: 4, lr: 1e-3, seed: 11 };
    let mut whole = Trainer::new(gpu, &data, options, None).unwrap();
    let straight = run(&mut whole, 3, None);
    assert_eq!(straight.len(), 9);

    // Stop in the middle of the second epoch, checkpoint to disk, and resume in a new trainer.
    let mut first = Trainer::new(gpu, &data, options, None).unwrap();
    let mut resumed = run(&mut first, 3, Some((1, 2)));
    let path = std::env::temp_dir().join(format!("manifold-resume-{}.safetensors", std::process::id()));
    first.checkpoint(gpu, &[]).unwrap().write(&path).unwrap();
    let checkpoint = Checkpoint::read(&path).unwrap();
    let mut second = Trainer::new(gpu, &data, options, Some((&checkpoint, &path))).unwrap();
    assert_eq!(second.position, first.position);
    resumed.extend(run(&mut second, 3, None));
    assert_eq!(resumed, straight, "the resumed loss sequence differs");

    // A different seed gives a different run.
    let mut other = Trainer::new(gpu, &data, TrainOptions { seed: 12, ..options }, None).unwrap();
    assert_ne!(run(&mut other, 1, None), straight[..3].to_vec());
}

#[test]
fn training_on_real_captures_lowers_the_validation_loss() {
    let test = "trainer::training_on_real_captures_lowers_the_validation_loss";
    let Some(folder) = shared_file(test, "data/bandai-namco-2/dataset-2_walk_normal_001.bvh") else { return };
    let folder = folder.parent().unwrap().to_path_buf();
    let files: Vec<_> = [
        "walk_normal_001",
        "walk_normal_002",
        "walk_active_001",
        "run_normal_001",
        "walk_youthful_003",
        "run_active_002",
        "walk_elderly_002",
        "walk-turn-left_normal_001",
    ]
    .iter()
    .map(|n| folder.join(format!("dataset-2_{n}.bvh")))
    .collect();
    let data = dataset::prepare(&files, &PrepareOptions { validation: 0.25, ..PrepareOptions::default() }, |_| {});
    assert!(data.skipped.is_empty(), "{:?}", data.skipped);
    let gpu = gpu();
    let mut trainer = Trainer::new(gpu, &data, TrainOptions { epochs: 4, batch: 4, lr: 1e-3, seed: 3 }, None).unwrap();
    assert!(trainer.validation_windows() > 0);
    let before = trainer.validation_loss(gpu).unwrap();
    run(&mut trainer, 4, None);
    let after = trainer.validation_loss(gpu).unwrap();
    eprintln!("validation loss {before:.4} → {after:.4} over {} training windows", trainer.train_windows());
    assert!(after < 0.7 * before, "validation loss {before} → {after}");
}

#[test]
fn a_diverging_run_stops_naming_the_step_and_the_fix() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    let mut trainer = Trainer::new(gpu, &data, TrainOptions { epochs: 50, batch: 4, lr: 1e9, seed: 1 }, None).unwrap();
    let error = loop {
        match trainer.next_batch(gpu) {
            Ok(Some(_)) => {}
            Ok(None) => {
                trainer.finish_epoch(gpu, 0.0).unwrap();
            }
            Err(e) => break e.to_string(),
        }
        assert!(trainer.position.epoch < 50, "lr 1e9 never diverged");
    };
    assert!(error.contains("at step") && error.contains("lower the learning rate"), "{error}");
}
