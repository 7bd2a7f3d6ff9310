//! Training every network: a resumed run repeats the uninterrupted one bit for bit, real data
//! lowers the validation loss (the 2016 CAE, the 2015 CAE, Υ and Γ), and a diverging run stops
//! with an error that says what to do.

mod common;

use common::{gpu, shared_file};
use manifold_core::Seed;
use manifold_model::autoencoder::{Arch, AutoencoderConfig};
use manifold_model::trainer::{EpochLog, TrainOptions, Trainer};
use manifold_model::{Autoencoder, Checkpoint, Footstepper, Network, Regressor, TrainGraph};

/// A fresh 2016 CAE from `seed`.
fn cae(seed: Seed) -> Autoencoder {
    Autoencoder::new(gpu(), AutoencoderConfig::default(), seed).unwrap()
}

/// A fresh Υ from `seed`, through a fresh (untrained) CAE.
fn regressor(seed: Seed) -> Regressor {
    Regressor::new(gpu(), cae(Seed(5)), seed).unwrap()
}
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

fn run<N: Network>(trainer: &mut Trainer<N>, until_epoch: u64, stop_at: Option<(u64, usize)>) -> Vec<u32> {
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

/// Trains the network `fresh` makes from the seed on `data` for `epochs`, stops at `stop` (epoch,
/// batch), checkpoints to disk, resumes in a new trainer, and checks the loss sequence against an
/// uninterrupted run.
fn resume_repeats<N: Network>(
    fresh: impl Fn(Seed) -> N,
    name: &str,
    data: &Dataset,
    epochs: u64,
    stop: (u64, usize),
    seed: u64,
    lr_decay: f32,
) {
    let gpu = gpu();
    let options = TrainOptions { epochs, batch: 4, lr: 1e-3, lr_decay, seed, ..Default::default() };
    let mut whole = Trainer::new(gpu, data, fresh(Seed(seed)), options).unwrap();
    let straight = run(&mut whole, epochs, None);
    assert_eq!(straight.len() as u64, epochs * whole.batches_per_epoch() as u64, "{name}");

    let mut first = Trainer::new(gpu, data, fresh(Seed(seed)), options).unwrap();
    let mut resumed = run(&mut first, epochs, Some(stop));
    let path = std::env::temp_dir().join(format!("manifold-resume-{name}-{}.safetensors", std::process::id()));
    first.checkpoint(gpu, &[]).unwrap().write(&path).unwrap();
    let checkpoint = Checkpoint::read(&path).unwrap();
    assert_eq!(checkpoint.arch, name);
    let mut second = Trainer::<N>::resume(gpu, data, &checkpoint, &path, epochs).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(second.position, first.position, "{name}");
    assert_eq!(second.options.seed, seed, "{name}: the seed comes back exactly");
    assert_eq!(second.options.lr, first.options.lr, "{name}: the rate comes back exactly");
    assert_eq!(second.options.lr_decay, lr_decay, "{name}");
    resumed.extend(run(&mut second, epochs, None));
    assert_eq!(resumed, straight, "{name}: the resumed loss sequence differs");

    // A different seed gives a different run.
    let mut other = Trainer::new(gpu, data, fresh(Seed(seed ^ 1)), TrainOptions { seed: seed ^ 1, ..options }).unwrap();
    assert_ne!(run(&mut other, 1, None), straight[..whole.batches_per_epoch()].to_vec(), "{name}");
}

/// With a seed above 2^53, which a float would round to another seed, and a rate that halves
/// every epoch: stopped within epoch 2, the run resumes at half its first rate and decays on.
#[test]
fn a_resumed_run_repeats_the_uninterrupted_one_bit_for_bit() {
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 12, 3);
    resume_repeats(cae, "cae2016", &data, 3, (1, 2), u64::MAX - 1, 0.5);
}

/// `lr_decay` multiplies the rate after every epoch: the log records each epoch's rate, the
/// checkpoint the next one, and the decayed run leaves the constant one after its first epoch.
#[test]
fn a_decaying_rate_falls_every_epoch_and_changes_the_run_from_the_second() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 8, 2);
    let trained = |lr_decay: f32| {
        let options = TrainOptions { epochs: 3, batch: 4, lr: 1e-3, lr_decay, seed: 7, ..Default::default() };
        let mut trainer = Trainer::new(gpu, &data, cae(Seed(7)), options).unwrap();
        let (mut losses, mut rates) = (Vec::new(), Vec::new());
        while trainer.position.epoch < 3 {
            match trainer.next_batch(gpu).unwrap() {
                Some(loss) => losses.push(loss.to_bits()),
                None => rates.push(trainer.finish_epoch(gpu, 0.0).unwrap().lr.unwrap()),
            }
        }
        (losses, rates, trainer.checkpoint(gpu, &[]).unwrap().meta)
    };
    let (constant, constant_rates, _) = trained(1.0);
    let (decayed, rates, meta) = trained(0.5);
    assert_eq!(constant_rates, [1e-3; 3]);
    assert_eq!(rates, [1e-3, 5e-4, 2.5e-4]);
    assert_eq!((meta["lr"].as_str(), meta["lr_decay"].as_str()), ("0.000125", "0.5"));
    let per_epoch = constant.len() / 3;
    assert_eq!(decayed[..per_epoch], constant[..per_epoch], "the first epoch trains at the first rate");
    assert_ne!(decayed[per_epoch..], constant[per_epoch..], "later epochs train at the decayed rate");
}

#[test]
fn a_checkpoint_with_a_malformed_epoch_log_or_resume_number_is_refused_by_name() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    let options = TrainOptions { epochs: 1, batch: 4, lr: 1e-3, seed: 3, ..Default::default() };
    let trainer = Trainer::new(gpu, &data, cae(Seed(3)), options).unwrap();
    let path = std::path::Path::new("run.safetensors");
    let mut checkpoint = trainer.checkpoint(gpu, &[]).unwrap();
    checkpoint.meta.insert("log".into(), "1,4,0.5,0.25,1.000\n2,8,half,0.25,1.000".into());
    let error = EpochLog::history(&checkpoint, path).unwrap_err().to_string();
    assert!(error.contains("run.safetensors") && error.contains("line 2") && error.contains("half"), "{error}");
    checkpoint.meta.insert("log".into(), "1,4,0.5,NaN,1.000".into());
    assert!(EpochLog::history(&checkpoint, path).unwrap()[0].validation_loss.is_nan(), "no validation set: NaN");
    for (key, value) in [("lr_decay", "1.5"), ("lr_decay", "NaN"), ("lr", "-0.001")] {
        let mut bad = checkpoint.clone();
        bad.meta.insert(key.into(), value.into());
        let error = Trainer::<Autoencoder>::resume(gpu, &data, &bad, path, 1).err().unwrap().to_string();
        assert!(error.contains("run.safetensors") && error.contains(&format!("`{key}` is {value}")), "{error}");
    }
    checkpoint.meta.insert("seed".into(), "1.8446744073709552e19".into());
    let error = Trainer::<Autoencoder>::resume(gpu, &data, &checkpoint, path, 1).err().unwrap().to_string();
    assert!(error.contains("run.safetensors") && error.contains("`seed`") && error.contains("u64"), "{error}");
}

/// A resumed run continues at another learning rate when asked (`train --resume … --lr`, the advice
/// after a spike): at rate 0 Adam leaves every parameter where the checkpoint had it, at the run's own
/// rate it moves them, and the checkpoint records the rate it ran at.
#[test]
fn a_resumed_run_takes_a_new_learning_rate() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 8, 2);
    let options = TrainOptions { epochs: 2, batch: 4, lr: 1e-3, seed: 5, ..Default::default() };
    let mut first = Trainer::new(gpu, &data, cae(Seed(5)), options).unwrap();
    run(&mut first, 1, None);
    let before = first.checkpoint(gpu, &[]).unwrap();
    let path = std::env::temp_dir().join(format!("manifold-new-lr-{}.safetensors", std::process::id()));
    before.write(&path).unwrap();
    let read = Checkpoint::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let continued = |lr: Option<f32>| {
        let mut trainer = Trainer::<Autoencoder>::resume(gpu, &data, &read, &path, 2).unwrap();
        if let Some(lr) = lr {
            trainer.set_lr(lr);
        }
        run(&mut trainer, 2, None);
        trainer.checkpoint(gpu, &[]).unwrap()
    };
    let (frozen, moving) = (continued(Some(0.0)), continued(None));
    assert_eq!((frozen.meta["lr"].as_str(), moving.meta["lr"].as_str()), ("0", "0.001"));
    assert_eq!(frozen.meta["epoch"], "2");
    for ((b, f), m) in before.params.iter().zip(&frozen.params).zip(&moving.params) {
        assert!(b.data == f.data, "{} moved at learning rate 0", b.name);
        assert!(b.data != m.data, "{} did not move at the run's own rate", b.name);
    }
}

/// A run resumes only on data in its own conventions: a dataset in other proportions (or quirks) is
/// refused by name, and so is one from before proportions were recorded, whose data was the source's.
#[test]
fn a_run_refuses_to_resume_on_data_of_another_body() {
    use manifold_motion::retarget::Proportions;
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    assert_eq!(data.proportions, "canonical-pelvis", "prepare's default body");
    let options = TrainOptions { epochs: 1, batch: 4, lr: 1e-3, seed: 3, ..Default::default() };
    let trainer = Trainer::new(gpu, &data, cae(Seed(3)), options).unwrap();
    let path = std::path::Path::new("run.safetensors");
    let checkpoint = trainer.checkpoint(gpu, &[]).unwrap();
    assert_eq!(checkpoint.meta["proportions"], "canonical-pelvis", "the checkpoint records the body");
    assert!(Trainer::<Autoencoder>::resume(gpu, &data, &checkpoint, path, 2).is_ok());
    for (body, name) in [(Proportions::Source, "source"), (Proportions::Canonical, "canonical")] {
        let other = subset(&dataset::synthetic(&PrepareOptions { proportions: body, ..Default::default() }), 4, 1);
        assert_eq!(other.proportions, name);
        let error = Trainer::<Autoencoder>::resume(gpu, &other, &checkpoint, path, 2).err().unwrap().to_string();
        assert!(
            error.contains("run.safetensors")
                && error.contains(&format!("this dataset has {name}"))
                && error.contains("--proportions canonical-pelvis"),
            "{error}"
        );
    }
    // A body this version does not know is refused when the model is opened, not read as another.
    let dir = std::env::temp_dir().join(format!("manifold-trainer-{}-body", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let unknown = dir.join("unknown-body.safetensors");
    let mut newer = checkpoint.clone();
    newer.meta.insert("proportions".into(), "canonical-hands".into());
    newer.write(&unknown).unwrap();
    let error = manifold_model::manifold::Manifold::load(gpu, &unknown).err().unwrap().to_string();
    assert!(error.contains("unknown-body.safetensors") && error.contains("\"canonical-hands\""), "{error}");
    let mut newer = checkpoint.clone();
    newer.meta.insert("quirks".into(), "future".into());
    newer.write(&unknown).unwrap();
    let error = manifold_model::manifold::Manifold::load(gpu, &unknown).err().unwrap().to_string();
    assert!(error.contains("unknown-body.safetensors") && error.contains("`quirks` is \"future\""), "{error}");
    let mut old = checkpoint.clone();
    old.meta.remove("proportions");
    let error = Trainer::<Autoencoder>::resume(gpu, &data, &old, path, 2).err().unwrap().to_string();
    assert!(error.contains("--proportions source"), "{error}");
    let mut quirks = checkpoint;
    quirks.meta.insert("quirks".into(), "original".into());
    let error = Trainer::<Autoencoder>::resume(gpu, &data, &quirks, path, 2).err().unwrap().to_string();
    assert!(error.contains("--quirks original"), "{error}");
}

/// Windows computed by an earlier build's features are not trained on: a fresh run refuses them and
/// says what changed, a run resumes only on windows of its own version, and a model trained on them
/// says so when it is opened, where the features it is now given differ from what it learnt.
#[test]
fn features_of_an_earlier_build_are_refused_for_training_and_named_when_a_model_opens() {
    use manifold_model::checkpoint::FEATURES_VERSION_KEY;
    use manifold_model::manifold::Manifold;
    use manifold_motion::features::VERSION;
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    assert_eq!(data.features_version, VERSION, "prepare records this build's features");
    let earlier = Dataset { features_version: 1, ..data.clone() };
    let options = TrainOptions { epochs: 1, batch: 4, lr: 1e-3, seed: 3, ..Default::default() };
    let error = Trainer::new(gpu, &earlier, cae(Seed(3)), options).err().unwrap().to_string();
    assert!(
        error.contains("in features 1 (")
            && error.contains("toe joints")
            && error.contains(&format!("computes features {VERSION}"))
            && error.contains("prepare it again"),
        "{error}"
    );
    let checkpoint = Trainer::new(gpu, &data, cae(Seed(3)), options).unwrap().checkpoint(gpu, &[]).unwrap();
    assert_eq!(checkpoint.meta[FEATURES_VERSION_KEY], VERSION.to_string(), "the checkpoint records the version");
    let path = std::path::Path::new("run.safetensors");
    let error = Trainer::<Autoencoder>::resume(gpu, &earlier, &checkpoint, path, 2).err().unwrap().to_string();
    assert!(
        error.contains("run.safetensors")
            && error.contains(&format!("in features {VERSION}, but this dataset is in features 1")),
        "{error}"
    );
    // A run from before the version was recorded trained on version 1, and carries on there alone.
    let mut unrecorded = checkpoint.clone();
    unrecorded.meta.remove(FEATURES_VERSION_KEY);
    assert!(Trainer::<Autoencoder>::resume(gpu, &earlier, &unrecorded, path, 2).is_ok());
    assert!(Trainer::<Autoencoder>::resume(gpu, &data, &unrecorded, path, 2).is_err());

    let dir = std::env::temp_dir().join(format!("manifold-trainer-{}-features", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let opened = |checkpoint: &Checkpoint, name: &str| {
        let file = dir.join(name);
        checkpoint.write(&file).unwrap();
        Manifold::load(gpu, &file)
    };
    assert_eq!(opened(&checkpoint, "current.safetensors").unwrap().stale_features(), None);
    // Version 2 changed only rigs without toe joints: a model of version 1 says so where its
    // training files were on maps that may lack them (an automatic map, a user's), not where every
    // one was on a map with toe joints.
    for (maps, warned) in
        [("canonical", false), ("bandai,cmu", false), ("auto", true), ("bandai,my-rig", true), ("", true)]
    {
        unrecorded.meta.insert("joint_map".into(), maps.into());
        let note = opened(&unrecorded, "unrecorded.safetensors").unwrap().stale_features();
        assert_eq!(note.is_some(), warned, "joint maps {maps:?}: {note:?}");
        if let Some(note) = note {
            assert!(note.contains("trained on windows in features 1") && note.contains("toe joints"), "{note}");
        }
    }
    let mut original = unrecorded.clone();
    original.meta.insert("quirks".into(), "original".into());
    let original = opened(&original, "original.safetensors").unwrap();
    assert_eq!(original.stale_features(), None, "the original's export did not change");
    let mut newer = checkpoint.clone();
    newer.meta.insert(FEATURES_VERSION_KEY.into(), (VERSION + 1).to_string());
    let error = opened(&newer, "newer.safetensors").err().unwrap().to_string();
    assert!(error.contains("newer.safetensors") && error.contains("newer build"), "{error}");
    // Windows that describe queries or styles must be in the features the model is given now.
    let model = opened(&checkpoint, "current.safetensors").unwrap();
    assert!(model.check_conventions(&data, path).is_ok());
    let error = model.check_conventions(&earlier, path).err().unwrap().to_string();
    assert!(
        error.contains("run.safetensors") && error.contains("in features 1") && error.contains("prepare it again"),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A fine-tuned run starts from a trained network on other data: the windows are normalised as the
/// network's were, whatever the new data's own statistics, so it first sees them as it learnt them;
/// Adam, the position and the options are the new run's. A checkpoint in other conventions, or one
/// whose normalisation could not divide every channel, is refused by name.
#[test]
fn a_fine_tuned_run_starts_from_the_trained_network_in_its_normalisation() {
    use manifold_model::trainer::Position;
    let gpu = gpu();
    let path = std::path::Path::new("trained.safetensors");
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 8, 2);
    let options = TrainOptions { epochs: 1, batch: 4, lr: 1e-3, seed: 5, ..Default::default() };
    let mut first = Trainer::new(gpu, &data, cae(Seed(5)), options).unwrap();
    run(&mut first, 1, None);
    let trained = first.checkpoint(gpu, &[]).unwrap();
    // The same windows under other statistics, as a dataset of other clips has.
    let other = Dataset {
        mean: data.mean.iter().map(|m| m + 0.5).collect(),
        std: data.std.iter().map(|s| s * 1.5).collect(),
        ..data.clone()
    };
    let new = TrainOptions { epochs: 1, batch: 4, lr: 2e-4, seed: 9, ..Default::default() };
    let mut tuned = Trainer::<Autoencoder>::fine_tune(gpu, &other, &trained, path, new, false).unwrap();
    assert_eq!((tuned.position, tuned.options), (Position::default(), new));
    let seen = |trainer: &Trainer<Autoencoder>| trainer.validation_loss(gpu).unwrap().to_bits();
    assert_eq!(seen(&tuned), seen(&first), "the trained network, shown the windows as it learnt them");
    let own = Trainer::new(gpu, &other, Autoencoder::from_checkpoint(gpu, &trained, path).unwrap(), new).unwrap();
    assert_ne!(seen(&own), seen(&first), "the new data's own statistics show the network other inputs");
    run(&mut tuned, 1, None);
    let after = tuned.checkpoint(gpu, &[]).unwrap();
    assert_eq!(
        (after.meta["epoch"].as_str(), after.meta["step"].as_str(), after.meta["seed"].as_str()),
        ("1", "2", "9")
    );
    assert!(after.mean == trained.mean && after.std == trained.std);
    // It resumes on the data it is fine-tuned on, which it recorded, and on no other.
    use manifold_model::trainer::{FINE_TUNED_DATA_KEY, trained_on};
    assert_eq!(after.meta[FINE_TUNED_DATA_KEY], other.normalisation_fingerprint());
    assert_ne!(other.normalisation_fingerprint(), data.normalisation_fingerprint());
    assert!(trained_on(&trained, &data) && !trained_on(&trained, &other));
    assert!(trained_on(&after, &other) && !trained_on(&after, &data));
    let resumed = Trainer::<Autoencoder>::resume(gpu, &other, &after, path, 2).unwrap();
    assert_eq!(seen(&resumed), seen(&tuned), "resumed, it normalises as it was fine-tuned");
    assert_eq!(resumed.checkpoint(gpu, &[]).unwrap().meta[FINE_TUNED_DATA_KEY], after.meta[FINE_TUNED_DATA_KEY]);
    assert!(after.params.iter().zip(&trained.params).all(|(a, t)| a.data != t.data), "a parameter did not move");

    // Kept, Adam goes on from the trained run's moments and step count, which a fresh Adam does
    // not; the first steps then move the network otherwise.
    let kept = Trainer::<Autoencoder>::fine_tune(gpu, &other, &trained, path, new, true).unwrap();
    let carried = kept.checkpoint(gpu, &[]).unwrap();
    assert_eq!(kept.position, Position { step: 2, ..Position::default() });
    assert!(carried.adam.is_some() && carried.adam == trained.adam, "the moments are the trained run's");
    let mut fresh = Trainer::<Autoencoder>::fine_tune(gpu, &other, &trained, path, new, false).unwrap();
    let zero = fresh.checkpoint(gpu, &[]).unwrap().adam.unwrap();
    assert!(zero.0.iter().chain(&zero.1).flatten().all(|&x| x == 0.0), "a fresh Adam starts from zero");
    // A fresh Adam's first step moves each weight by the rate, whatever its gradient (m̂ / √v̂ is
    // g / (|g| + ε), less only where |g| is near ε), and by no more; the kept moments weigh each
    // gradient by its history.
    let at_rate = |trainer: &mut Trainer<Autoencoder>| {
        trainer.next_batch(gpu).unwrap().unwrap();
        let moved = trainer.checkpoint(gpu, &[]).unwrap();
        let deltas: Vec<f32> = moved
            .params
            .iter()
            .zip(&trained.params)
            .flat_map(|(m, t)| m.data.iter().zip(&t.data).map(|(a, b)| (a - b).abs()))
            .collect();
        let moved = deltas.iter().filter(|&&d| d > 0.0).count();
        assert!(moved > deltas.len() / 4, "{moved} of {} weights moved", deltas.len());
        let near = deltas.iter().filter(|&&d| (0.75..1.001).contains(&(d / new.lr))).count();
        (near as f64 / moved as f64, deltas.iter().fold(0.0f32, |a, &d| a.max(d)) / new.lr)
    };
    let (fresh_share, mut kept) = (at_rate(&mut fresh), kept);
    let kept_share = at_rate(&mut kept);
    assert!(
        fresh_share.0 > 0.6 && fresh_share.1 < 1.001 && kept_share.0 < 0.2,
        "the share of moved weights that moved by 0.75-1 times the rate, and the most any moved: fresh \
         {fresh_share:?}, kept {kept_share:?}"
    );
    assert_eq!(kept.position.step, 3);
    let mut finished = trained.clone();
    finished.adam = None;
    let error = Trainer::<Autoencoder>::fine_tune(gpu, &other, &finished, path, new, true).err().unwrap().to_string();
    assert!(error.contains("trained.safetensors") && error.contains("no Adam state"), "{error}");

    let refused = |edit: &dyn Fn(&mut Checkpoint)| {
        let mut checkpoint = trained.clone();
        edit(&mut checkpoint);
        Trainer::<Autoencoder>::fine_tune(gpu, &other, &checkpoint, path, new, false).err().unwrap().to_string()
    };
    let error = refused(&|c| {
        c.meta.insert("quirks".into(), "original".into());
    });
    assert!(error.contains("trained.safetensors") && error.contains("--quirks original"), "{error}");
    let error = refused(&|c| c.std[3] = 0.0);
    assert!(error.contains("trained.safetensors") && error.contains("the std of channel 3 is 0"), "{error}");
    let error = refused(&|c| {
        c.mean.pop();
    });
    assert!(error.contains("normalisation has 72 / 73 channels"), "{error}");
    let earlier = Dataset { features_version: 1, ..other.clone() };
    let error = Trainer::<Autoencoder>::fine_tune(gpu, &earlier, &trained, path, new, false).err().unwrap().to_string();
    assert!(error.contains("in features 1 (") && error.contains("prepare it again"), "{error}");
    // A network of an earlier build's features (or an imported one) fine-tunes on this build's, and
    // the run is this build's; it would not resume there. A newer build's is refused.
    use manifold_model::checkpoint::FEATURES_VERSION_KEY;
    let mut unrecorded = trained.clone();
    unrecorded.meta.remove(FEATURES_VERSION_KEY);
    assert!(Trainer::<Autoencoder>::resume(gpu, &data, &unrecorded, path, 2).is_err());
    let tuned = Trainer::<Autoencoder>::fine_tune(gpu, &other, &unrecorded, path, new, false).unwrap();
    let version = manifold_motion::features::VERSION.to_string();
    assert_eq!(tuned.checkpoint(gpu, &[]).unwrap().meta[FEATURES_VERSION_KEY], version);
    let error = refused(&|c| {
        c.meta.insert(FEATURES_VERSION_KEY.into(), "99".into());
    });
    assert!(error.contains("newer build"), "{error}");
}

#[test]
fn every_other_network_resumes_bit_for_bit_too() {
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 8, 2);
    let autoencoder = |config: AutoencoderConfig| move |seed| Autoencoder::new(gpu(), config, seed).unwrap();
    resume_repeats(autoencoder(AutoencoderConfig::of(Arch::Cae2016Tied)), "cae2016-tied", &data, 2, (1, 1), 11, 1.0);
    resume_repeats(autoencoder(AutoencoderConfig::cae2015()), "cae2015", &data, 2, (1, 1), 11, 1.0);
    resume_repeats(regressor, "regressor", &data, 2, (1, 1), 11, 1.0);
    resume_repeats(|seed| Footstepper::new(gpu(), seed).unwrap(), "footstepper", &data, 2, (1, 1), 11, 1.0);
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
    let options = TrainOptions { epochs: 4, batch: 4, lr: 1e-3, seed: 3, ..Default::default() };
    let mut trainer = Trainer::new(gpu, &data, cae(Seed(3)), options).unwrap();
    assert!(trainer.validation_windows() > 0);
    let before = trainer.validation_loss(gpu).unwrap();
    run(&mut trainer, 4, None);
    let after = trainer.validation_loss(gpu).unwrap();
    eprintln!("cae2016: validation loss {before:.4} → {after:.4} over {} training windows", trainer.train_windows());
    assert!(after < 0.7 * before, "validation loss {before} → {after}");

    // The 2015 model, then Υ through the CAE just trained, then Γ, on the same captures.
    let seed = Seed(options.seed);
    lowers(Autoencoder::new(gpu, AutoencoderConfig::cae2015(), seed).unwrap(), &data, options, 4, 0.9);
    lowers(Regressor::new(gpu, trainer.model, seed).unwrap(), &data, options, 4, 0.9);
    lowers(Footstepper::new(gpu, seed).unwrap(), &data, options, 30, 0.9);
}

/// Trains `model` on `data` for `epochs` at its default rate and checks that the validation loss
/// falls below `factor` times its start.
fn lowers<N: Network>(model: N, data: &Dataset, options: TrainOptions, epochs: u64, factor: f64) {
    let (gpu, name) = (gpu(), model.arch());
    let options = TrainOptions { epochs, lr: model.default_lr(), ..options };
    let mut trainer = Trainer::new(gpu, data, model, options).unwrap();
    let before = trainer.validation_loss(gpu).unwrap();
    run(&mut trainer, epochs, None);
    let after = trainer.validation_loss(gpu).unwrap();
    eprintln!("{name}: validation loss {before:.4} → {after:.4}");
    assert!(after < factor * before, "{name}: validation loss {before} → {after}");
}

#[test]
fn a_diverging_run_stops_naming_the_step_and_the_fix() {
    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    let options = TrainOptions { epochs: 50, batch: 4, lr: 1e9, seed: 1, ..Default::default() };
    let mut trainer = Trainer::new(gpu, &data, cae(Seed(1)), options).unwrap();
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

/// The normalised windows of `data`'s training split, `(N, channels, frames)`.
fn normalised_training_windows(data: &Dataset) -> (Vec<f32>, usize) {
    let frames = data.window;
    let mut out = Vec::new();
    let mut count = 0;
    for n in (0..data.len()).filter(|&n| data.window_split[n] == 0) {
        out.extend(data.window(n).iter().enumerate().map(|(i, &x)| (x - data.mean[i / frames]) / data.std[i / frames]));
        count += 1;
    }
    (out, count)
}

/// The bone-length term (`train --bone-weight`) in a training step: its loss is the CPU reference's
/// on the step's own output against the clean input (not the dropped-out one), in the slot after
/// the weight penalties; a network that outputs no pose is refused it by name.
#[test]
fn the_bone_term_holds_a_steps_output_to_its_inputs_bones() {
    use manifold_core::Shape;
    use manifold_core::ops::adam::Adam;
    use manifold_model::net::{Stores, Task};
    use manifold_model::trainer::bone_term;

    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    let (x, _) = normalised_training_windows(&data);
    let model = cae(Seed(9));
    let shape = Shape::new(4, 73, data.window);
    let mut objective = model.objective(shape);
    let term = bone_term(73, &data.mean, &data.std, 3.0).unwrap();
    assert_eq!(term.bones.len(), 20, "every bone of the canonical skeleton below the hips");
    objective.bone_lengths = Some(term.clone());
    let layers = model.layers();
    let task = Task { layers: &layers, stores: Stores::own(&model.store), target: None, objective: &objective };
    let adam = Adam { lr: 0.0, ..Adam::default() };
    let mut step = TrainGraph::new(gpu, task, shape, adam, Seed(2)).unwrap();
    assert_eq!(step.terms(), 4, "reconstruction, two weight penalties, the bones");
    step.input().upload(gpu, &x).unwrap();
    let terms = step.step(gpu, true).unwrap().unwrap();
    let out = step.output().download(gpu).unwrap();
    let map =
        manifold_core::reference::bone_length::Mapped { gain: &term.gain, offset: &term.offset, reference: Some(&x) };
    let want = manifold_core::reference::bone_length::forward_mapped(&term.bones, shape, &out, Some(&map), 3.0);
    assert!(want > 1e-3, "an untrained decoder's bones are not the input's: {want}");
    assert!((terms[3] - want).abs() <= 1e-4 * want, "the step's bone term {} against the reference's {want}", terms[3]);

    let error = bone_term(4, &data.mean, &data.std, 1.0).err().unwrap().to_string();
    assert!(error.contains("--bone-weight") && error.contains("outputs 4 channels"), "{error}");
}

/// The bone term on the clean pass (`BoneTerm::clean`): its loss is the CPU reference's on the
/// network's inference output (no dropout, the spread depool), the reconstruction `eval`
/// measures, and its gradient is the training pass's plus the bone term's through the clean
/// layers, as a step of those layers alone gives it, at every step, not only the first.
#[test]
fn a_clean_bone_term_measures_the_inference_output_and_adds_its_gradient() {
    use manifold_core::ops::adam::Adam;
    use manifold_core::{Part, Shape, Tensor};
    use manifold_model::net::{self, BoneTerm, Layer, Objective, Stores, Task};
    use manifold_model::trainer::bone_term;

    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 4, 1);
    let (x, _) = normalised_training_windows(&data);
    let model = cae(Seed(9));
    let shape = Shape::new(4, 73, data.window);
    let layers = model.layers();
    let clean_layers: Vec<Layer> = layers
        .iter()
        .filter(|l| !matches!(l, Layer::Dropout(_)))
        .map(|l| if matches!(l, Layer::Depool) { Layer::Spread } else { l.clone() })
        .collect();
    // Two steps at rate 0 of `layers` towards `objective` (a gradient left over from the first
    // would show in the second): the second's loss terms and every gradient.
    let step = |layers: &[Layer], objective: &Objective| {
        let task = Task { layers, stores: Stores::own(&model.store), target: None, objective };
        let mut graph = TrainGraph::new(gpu, task, shape, Adam { lr: 0.0, ..Adam::default() }, Seed(2)).unwrap();
        graph.input().upload(gpu, &x).unwrap();
        graph.step(gpu, false).unwrap();
        let terms = graph.step(gpu, true).unwrap().unwrap();
        let grads: Vec<f32> = net::parameters(layers)
            .iter()
            .flat_map(|(name, _)| model.store.download(gpu, Part::Grad, name).unwrap())
            .collect();
        (terms, grads)
    };
    let plain = model.objective(shape);
    let with = |term: &BoneTerm| Objective { bone_lengths: Some(term.clone()), ..plain.clone() };
    let mut term = bone_term(73, &data.mean, &data.std, 3.0).unwrap();
    term.clean = true;
    let (terms, full) = step(&layers, &with(&term));
    assert_eq!(terms.len(), 4, "reconstruction, two weight penalties, the bones");

    let input = Tensor::zeros(gpu, shape).unwrap();
    input.upload(gpu, &x).unwrap();
    let out = net::infer(gpu, &layers, Stores::own(&model.store), &input).unwrap().download(gpu).unwrap();
    let map =
        manifold_core::reference::bone_length::Mapped { gain: &term.gain, offset: &term.offset, reference: Some(&x) };
    let want = manifold_core::reference::bone_length::forward_mapped(&term.bones, shape, &out, Some(&map), 3.0);
    assert!(want > 1e-3, "an untrained decoder's bones are not the input's: {want}");
    assert!((terms[3] - want).abs() <= 1e-4 * want, "the clean bone term {} against the reference's {want}", terms[3]);

    let (_, main) = step(&layers, &plain);
    term.clean = false;
    let (_, clean_with) = step(&clean_layers, &with(&term));
    let (_, clean_without) = step(&clean_layers, &plain);
    let scale = full.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let worst =
        (0..full.len()).map(|i| (full[i] - (main[i] + clean_with[i] - clean_without[i])).abs()).fold(0.0f32, f32::max);
    assert!(scale > 0.0 && worst <= 1e-4 * scale, "gradients {worst} apart, against {scale} at most");
    let bones_alone = (0..full.len()).map(|i| (clean_with[i] - clean_without[i]).abs()).fold(0.0f32, f32::max);
    assert!(bones_alone > 1e-2 * scale, "the bone term moves the gradient ({bones_alone} of {scale})");
}

/// Trained with the bone term, a CAE's reconstructions keep the input's bones closer than the
/// same run's without it; the checkpoint records the weight, a resumed run keeps it, and it can be
/// changed from there on.
#[test]
fn training_with_the_bone_term_keeps_bone_lengths_and_resumes_with_it() {
    use manifold_core::{Shape, Tensor};
    use manifold_model::trainer::bone_term;

    let gpu = gpu();
    let data = subset(&dataset::synthetic(&PrepareOptions::default()), 8, 2);
    let (x, count) = normalised_training_windows(&data);
    let shape = Shape::new(count, 73, data.window);
    let term = bone_term(73, &data.mean, &data.std, 1.0).unwrap();
    let map =
        manifold_core::reference::bone_length::Mapped { gain: &term.gain, offset: &term.offset, reference: Some(&x) };
    let trained = |bone_weight: f32| {
        let options = TrainOptions { epochs: 6, batch: 4, lr: 1e-3, seed: 4, bone_weight, ..Default::default() };
        let mut trainer = Trainer::new(gpu, &data, cae(Seed(4)), options).unwrap();
        run(&mut trainer, 6, None);
        let input = Tensor::from_slice(gpu, shape, &x).unwrap();
        let out = trainer.model.reconstruct(gpu, &input).unwrap().download(gpu).unwrap();
        let error = manifold_core::reference::bone_length::forward_mapped(&term.bones, shape, &out, Some(&map), 1.0);
        (error, trainer)
    };
    let (plain, _) = trained(0.0);
    let (held, trainer) = trained(10.0);
    eprintln!("mean squared bone-length error, in joint stds squared: {plain:.5} without the term, {held:.5} with it");
    assert!(held < 0.5 * plain, "the bone term at weight 10 left the error at {held}, against {plain} without it");

    let checkpoint = trainer.checkpoint(gpu, &[]).unwrap();
    assert_eq!(checkpoint.meta["bone_weight"], "10");
    let path = std::path::Path::new("bones.safetensors");
    let mut resumed = Trainer::<Autoencoder>::resume(gpu, &data, &checkpoint, path, 7).unwrap();
    assert_eq!(resumed.options.bone_weight, 10.0);
    resumed.set_bone_weight(gpu, 0.0).unwrap();
    assert!(!resumed.checkpoint(gpu, &[]).unwrap().meta.contains_key("bone_weight"), "0 is the original's objective");
    let mut bad = checkpoint.clone();
    bad.meta.insert("bone_weight".into(), "-1".into());
    let error = Trainer::<Autoencoder>::resume(gpu, &data, &bad, path, 7).err().unwrap().to_string();
    assert!(error.contains("bones.safetensors") && error.contains("`bone_weight` is -1"), "{error}");
    let mut bad = checkpoint.clone();
    bad.meta.insert("bone_pass".into(), "sideways".into());
    let error = Trainer::<Autoencoder>::resume(gpu, &data, &bad, path, 7).err().unwrap().to_string();
    assert!(error.contains("`bone_pass` is \"sideways\", not `training` or `clean`"), "{error}");
    let mut clean = checkpoint.clone();
    clean.meta.insert("bone_pass".into(), "clean".into());
    let resumed = Trainer::<Autoencoder>::resume(gpu, &data, &clean, path, 7).unwrap();
    assert_eq!(resumed.options.bone_pass, manifold_model::trainer::BonePass::Clean);
    assert_eq!(resumed.checkpoint(gpu, &[]).unwrap().meta["bone_pass"], "clean", "kept through a resume");
    // The foot-contact network outputs a gait, not a pose.
    let options = TrainOptions { epochs: 1, batch: 4, bone_weight: 1.0, ..Default::default() };
    let error = Trainer::new(gpu, &data, Footstepper::new(gpu, Seed(1)).unwrap(), options).err().unwrap().to_string();
    assert!(error.contains("--bone-weight") && error.contains("not the 73 of a pose"), "{error}");
}
