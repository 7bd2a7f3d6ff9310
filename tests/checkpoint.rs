//! Checkpoints on disk: the released weights through `import-holden`'s path reproduce the golden
//! vectors, a checkpoint reads back as written, and damaged files are errors that say so.

mod common;

use common::{assert_close, gpu, shared_file};
use manifold_core::{Shape, Tensor};
use manifold_model::autoencoder::{self, Arch, AutoencoderConfig};
use manifold_model::checkpoint::{Checkpoint, Named};
use manifold_model::footstepper::{self, Stepping};
use manifold_model::manifold::Manifold;
use manifold_model::{Autoencoder, Footstepper, Network, holden, npz};

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("manifold-checkpoint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn imported_release_reproduces_the_golden_vectors_through_the_model() {
    let test = "checkpoint::imported_release_reproduces_the_golden_vectors_through_the_model";
    let Some(network) = shared_file(test, "data/holden-release/network_core.npz") else { return };
    let preprocess = shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let golden = npz::read(&shared_file(test, "data/holden-release/golden_cae_flip.npz").unwrap()).unwrap();
    let path = scratch("holden.safetensors");
    holden::import_core(&network, &preprocess).unwrap().write(&path).unwrap();
    let checkpoint = Checkpoint::read(&path).unwrap();
    assert_eq!(checkpoint.meta.get("quirks").map(String::as_str), Some("original"));
    assert!((checkpoint.std[3] - 8.067_039).abs() < 1e-5, "pooled Xstd {}", checkpoint.std[3]);
    let gpu = gpu();
    let model = Autoencoder::from_checkpoint(gpu, &checkpoint, &path).unwrap();
    assert_eq!(model.parameter_count(), 934_729);
    let x = Tensor::from_slice(gpu, Shape::new(1, 73, 240), &golden["X"].data).unwrap();
    let y = model.reconstruct(gpu, &x).unwrap().download(gpu).unwrap();
    assert_close("golden Y through the checkpoint", &y, &golden["Y"].data, 1e-4, 0.0);
}

#[test]
fn imported_footstepper_reproduces_the_golden_gait_and_contacts() {
    let test = "checkpoint::imported_footstepper_reproduces_the_golden_gait_and_contacts";
    let Some(network) = shared_file(test, "data/holden-release/network_footstepper.npz") else { return };
    let own = shared_file(test, "data/holden-release/preprocess_footstepper.npz").unwrap();
    let core = shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let golden = npz::read(&shared_file(test, "data/holden-release/golden_footstepper_curve30.npz").unwrap()).unwrap();
    let path = scratch("holden-footstepper.safetensors");
    holden::import_footstepper(&network, &own, &core).unwrap().write(&path).unwrap();
    let checkpoint = Checkpoint::read(&path).unwrap();
    let gpu = gpu();
    let footstepper = Footstepper::from_checkpoint(gpu, &checkpoint, &path).unwrap();
    assert_eq!(footstepper.parameter_count(), 26_949);
    // The released trajectory from frame 30, normalised with the CAE's root-motion statistics.
    let (trajectory, frames) = (&golden["T"], 7200);
    assert_eq!(trajectory.shape, [3, frames]);
    let normalised: Vec<f32> = trajectory
        .data
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let c = 66 + i / frames;
            (v - checkpoint.mean[c]) / checkpoint.std[c]
        })
        .collect();
    let gait = footstepper.gait(gpu, &normalised).unwrap();
    assert_close("golden gait W", &gait, &golden["W"].data, 1e-4, 0.0);
    let contacts = footstepper::contacts(&gait, Stepping::default());
    let differ = contacts.iter().zip(&golden["contacts"].data).filter(|(a, b)| a != b).count();
    // Every label, as the README says: the gait is within 1e-4 and no label sits on the threshold.
    assert_eq!(differ, 0, "{differ} of {} contact labels differ from the golden ones", contacts.len());
}

/// A 2016 CAE projects a clip whose length its pooling does not divide (101 frames): padded by
/// repeating the last frame, normalised, through the network, cut back to 101 frames and mapped out
/// again, exactly as the composed CPU reference does it (conv, ReLU, max-pool, spread depool, conv).
#[test]
fn an_odd_length_clip_projects_as_the_cpu_reference_does() {
    use manifold_core::ops::activation::Activation;
    use manifold_core::ops::conv1d::Conv1d;
    use manifold_core::ops::depool::Depool;
    use manifold_core::reference as r;
    let gpu = gpu();
    let config = AutoencoderConfig::default();
    let model = Autoencoder::new(gpu, config, manifold_core::Seed(4)).unwrap();
    let params = model.named_parameters(gpu, manifold_core::Part::Value).unwrap();
    let mean: Vec<f32> = (0..73).map(|c| (c as f32 * 0.7).sin()).collect();
    let std: Vec<f32> = (0..73).map(|c| 0.5 + (c % 5) as f32 * 0.25).collect();
    let checkpoint = Checkpoint {
        arch: "cae2016".into(),
        params: params.clone(),
        mean: mean.clone(),
        std: std.clone(),
        ..Checkpoint::default()
    };
    let path = scratch("cae2016-odd.safetensors");
    checkpoint.write(&path).unwrap();
    let manifold = Manifold::load(gpu, &path).unwrap();
    let frames = 101;
    let features: Vec<f32> = (0..frames * 73).map(|i| ((i % 89) as f32 * 0.31).cos() * 2.0).collect();
    let got = manifold.reconstruct(gpu, &features).unwrap();

    let weight = |name: &str| &params.iter().find(|p| p.name == name).unwrap().data;
    let padded = 102;
    let mut x = vec![0.0f32; 73 * padded];
    for t in 0..padded {
        for c in 0..73 {
            x[c * padded + t] = (features[t.min(frames - 1) * 73 + c] - mean[c]) / std[c];
        }
    }
    let (encoder, decoder) = (Conv1d { c_in: 73, c_out: 256, width: 25 }, Conv1d { c_in: 256, c_out: 73, width: 25 });
    let z = r::conv1d::forward(encoder, 1, padded, &x, weight("encoder.weight"), weight("encoder.bias"));
    let (h, _) = r::maxpool::forward(&r::activation::forward(Activation::Relu, &z));
    let y = r::conv1d::forward(
        decoder,
        1,
        padded,
        &r::depool::forward(Depool::Spread, &h),
        weight("decoder.weight"),
        weight("decoder.bias"),
    );
    let mut want = vec![0.0f32; frames * 73];
    for t in 0..frames {
        for c in 0..73 {
            want[t * 73 + c] = y[c * padded + t] * std[c] + mean[c];
        }
    }
    assert_close("a 101-frame clip through the CAE", &got, &want, 2e-4, 1e-4);
}

/// A 2015 model's checkpoint loads as a manifold and projects a clip whose length its three pooling
/// layers do not divide (101 frames) as the CPU reference ops composed by hand do: padded to 104
/// frames by repeating the last, three conv–tanh–pool layers, the tied inverse projection back
/// (atanh, spread, minus the bias, the transposed kernel), cut back to 101. The biases are not zero,
/// so that their sign is checked too.
#[test]
fn a_2015_checkpoint_projects_clips_of_any_length() {
    use manifold_core::ops::activation::Activation;
    use manifold_core::ops::conv1d::Conv1d;
    use manifold_core::ops::depool::Depool;
    use manifold_core::reference as r;
    let gpu = gpu();
    let model = Autoencoder::new(gpu, AutoencoderConfig::cae2015(), manifold_core::Seed(3)).unwrap();
    let mut params = model.named_parameters(gpu, manifold_core::Part::Value).unwrap();
    for p in params.iter_mut().filter(|p| p.name.ends_with(".bias")) {
        p.data.iter_mut().enumerate().for_each(|(i, v)| *v = 0.2 * (i as f32 * 0.9).sin());
    }
    let std: Vec<f32> = (0..73).map(|c| 0.75 + (c % 3) as f32 * 0.5).collect();
    let checkpoint = Checkpoint {
        arch: "cae2015".into(),
        params: params.clone(),
        mean: vec![0.1; 73],
        std: std.clone(),
        ..Checkpoint::default()
    };
    let path = scratch("cae2015.safetensors");
    checkpoint.write(&path).unwrap();
    let manifold = Manifold::load(gpu, &path).unwrap();
    assert_eq!(manifold.model.config.arch, Arch::Cae2015);
    assert_eq!(manifold.model.parameter_count(), model.parameter_count());
    let frames = 101;
    let features: Vec<f32> = (0..frames * 73).map(|i| ((i % 97) as f32 * 0.37).sin()).collect();
    let got = manifold.reconstruct(gpu, &features).unwrap();

    let weight = |name: String| params.iter().find(|p| p.name == name).unwrap().data.clone();
    let padded = 104;
    let mut x = vec![0.0f32; 73 * padded];
    for t in 0..padded {
        for c in 0..73 {
            x[c * padded + t] = (features[t.min(frames - 1) * 73 + c] - 0.1) / std[c];
        }
    }
    let sizes = [73, 64, 128, 256];
    let conv = |k: usize| Conv1d { c_in: sizes[k], c_out: sizes[k + 1], width: 15 };
    let mut h = x;
    for k in 0..3 {
        let (w, b) = (weight(format!("layer{}.weight", k + 1)), weight(format!("layer{}.bias", k + 1)));
        let z = r::conv1d::forward(conv(k), 1, padded >> k, &h, &w, &b);
        h = r::maxpool::forward(&r::activation::forward(Activation::Tanh, &z)).0;
    }
    for k in (0..3).rev() {
        let (w, b) = (weight(format!("layer{}.weight", k + 1)), weight(format!("layer{}.bias", k + 1)));
        let spread = r::depool::forward(Depool::Spread, &r::activation::forward(Activation::Atanh, &h));
        let n = padded >> k;
        let centred: Vec<f32> = spread.iter().enumerate().map(|(i, v)| v - b[i / n]).collect();
        h = r::conv1d::backward_input(conv(k), 1, n, &centred, &w);
    }
    let mut want = vec![0.0f32; frames * 73];
    for t in 0..frames {
        for c in 0..73 {
            want[t * 73 + c] = h[c * padded + t] * std[c] + 0.1;
        }
    }
    assert_close("a 101-frame clip through the 2015 CAE", &got, &want, 2e-4, 1e-4);
}

#[test]
fn a_checkpoint_reads_back_as_written() {
    let path = scratch("round-trip.safetensors");
    let checkpoint = Checkpoint {
        arch: "cae2016".into(),
        params: vec![
            Named { name: "a".into(), shape: vec![2, 3], data: vec![1.0, -2.0, 3.5, 0.0, 1e-8, 7.0] },
            Named { name: "b".into(), shape: vec![1], data: vec![0.25] },
        ],
        adam: Some((vec![vec![0.1; 6], vec![0.2]], vec![vec![0.3; 6], vec![0.4]])),
        mean: vec![0.5; 73],
        std: vec![2.0; 73],
        meta: [("step".to_string(), "1200".to_string()), ("quirks".to_string(), "corrected".to_string())].into(),
    };
    checkpoint.write(&path).unwrap();
    assert_eq!(Checkpoint::read(&path).unwrap(), checkpoint);
    // The same checkpoint is the same bytes, whatever order the metadata's hash map holds.
    let first = std::fs::read(&path).unwrap();
    for _ in 0..4 {
        checkpoint.write(&path).unwrap();
        assert!(std::fs::read(&path).unwrap() == first, "a checkpoint written again has other bytes");
    }
}

#[test]
fn damaged_checkpoints_are_errors_that_name_the_file() {
    let good = scratch("good.safetensors");
    let checkpoint =
        Checkpoint { arch: "cae2016".into(), mean: vec![0.0; 73], std: vec![1.0; 73], ..Checkpoint::default() };
    checkpoint.write(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cases: [(&str, Vec<u8>); 4] = [
        ("truncated", bytes[..bytes.len() / 2].to_vec()),
        ("empty", Vec::new()),
        ("garbage", b"definitely not a checkpoint".to_vec()),
        ("header-flipped", {
            let mut b = bytes.clone();
            b[12] ^= 0xff;
            b
        }),
    ];
    for (name, damaged) in cases {
        let path = scratch(&format!("{name}.safetensors"));
        std::fs::write(&path, damaged).unwrap();
        let error = Checkpoint::read(&path).expect_err(name).to_string();
        assert!(error.contains(&path.display().to_string()), "{name}: {error}");
    }
    // A dataset is a safetensors file too, but not a checkpoint.
    let other = scratch("foreign.safetensors");
    let tensor = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &[0, 0, 0, 0]).unwrap();
    safetensors::tensor::serialize_to_file([("x", tensor)], None, &other).unwrap();
    let error = Checkpoint::read(&other).unwrap_err().to_string();
    assert!(error.contains("not a Manifold checkpoint"), "{error}");
}

/// A checkpoint of `network` as `train` writes one, without Adam's moments.
fn checkpoint_of<N: Network>(network: &N) -> Checkpoint {
    let (params, _) = network.named(gpu()).unwrap();
    Checkpoint {
        arch: network.arch().into(),
        params,
        adam: None,
        mean: vec![0.0; 73],
        std: vec![1.0; 73],
        meta: network.metadata().into_iter().collect(),
    }
}

/// Loads `checkpoint` as an `N`: Ok when it is one, otherwise the error, which must name the file,
/// what the file holds and the command that makes an `N`.
fn load_as<N: Network>(checkpoint: &Checkpoint) -> Result<N, String> {
    let path = std::path::Path::new("given.safetensors");
    N::from_checkpoint(gpu(), checkpoint, path).map_err(|e| {
        let text = e.to_string();
        let named = text.contains("given.safetensors") && text.contains(&format!("`{}`", checkpoint.arch));
        assert!(named && text.contains(N::WHAT) && text.contains(N::TRAINED_BY), "{text}");
        text
    })
}

#[test]
fn every_network_loads_from_its_own_checkpoints_and_refuses_the_others() {
    use manifold_core::{Part, Seed};
    use manifold_model::Regressor;
    let gpu = gpu();
    let small = |arch| AutoencoderConfig { hidden: 8, width: 5, ..AutoencoderConfig::of(arch) };
    let mut caes: Vec<Autoencoder> =
        Arch::ALL.into_iter().map(|arch| Autoencoder::new(gpu, small(arch), Seed(1)).unwrap()).collect();
    let spared = AutoencoderConfig { spare_root_motion: true, ..small(Arch::Cae2016) };
    caes.push(Autoencoder::new(gpu, spared, Seed(5)).unwrap());
    let corrupted = AutoencoderConfig { input_rate: Some(0.5), ..small(Arch::Cae2016) };
    caes.push(Autoencoder::new(gpu, corrupted, Seed(6)).unwrap());
    let regressor =
        Regressor::new(gpu, Autoencoder::new(gpu, small(Arch::Cae2016Tied), Seed(2)).unwrap(), Seed(3)).unwrap();
    let mut stepper = Footstepper::new(gpu, Seed(4)).unwrap();
    stepper.output_mean = [0.5, 1.0, 1.5, 2.0, 2.5];
    stepper.output_std = [0.25, 0.5, 0.75, 1.0, 1.25];

    let value = |store: &manifold_core::ParamStore, name: &str| store.download(gpu, Part::Value, name).unwrap();
    for cae in &caes {
        let checkpoint = checkpoint_of(cae);
        let Ok(back) = load_as::<Autoencoder>(&checkpoint) else { panic!("{}", cae.arch()) };
        assert_eq!(back.config, cae.config, "{}", cae.arch());
        assert_eq!(checkpoint_of(&back), checkpoint, "{}: the weights come back", cae.arch());
        assert!(load_as::<Regressor>(&checkpoint).is_err());
        assert!(load_as::<Footstepper>(&checkpoint).is_err());
    }
    // The input dropout's own rate comes back; a checkpoint without one drops at the hidden
    // layers' rate, and a rate that is none is refused by name.
    let mut rated = checkpoint_of(&caes[caes.len() - 1]);
    assert_eq!(rated.meta.get(autoencoder::INPUT_RATE_KEY).map(String::as_str), Some("0.5"));
    assert_eq!(load_as::<Autoencoder>(&rated).unwrap().config.input_rate, Some(0.5));
    rated.meta.insert(autoencoder::INPUT_RATE_KEY.into(), "1.5".into());
    let error = Autoencoder::from_checkpoint(gpu, &rated, std::path::Path::new("rated.safetensors")).err().unwrap();
    assert!(error.to_string().contains("`input_dropout_rate` is `1.5`"), "{error}");
    rated.meta.remove(autoencoder::INPUT_RATE_KEY);
    assert_eq!(load_as::<Autoencoder>(&rated).unwrap().config.input_rate, None);
    assert!(!checkpoint_of(&caes[0]).meta.contains_key(autoencoder::INPUT_RATE_KEY), "the default is not written");
    // A checkpoint from before the input dropout could spare channels spares none; a value this
    // version does not know is refused by name.
    let mut older = checkpoint_of(&caes[caes.len() - 2]);
    older.meta.remove(autoencoder::SPARED_KEY);
    assert!(!load_as::<Autoencoder>(&older).unwrap().config.spare_root_motion);
    older.meta.insert(autoencoder::SPARED_KEY.into(), "<all>".into());
    let error = Autoencoder::from_checkpoint(gpu, &older, std::path::Path::new("given.safetensors")).err().unwrap();
    let error = error.to_string();
    assert!(error.contains("given.safetensors") && error.contains("`input_dropout_spares` is `<all>`"), "{error}");
    assert!(error.contains("`none` and `root_motion`"), "{error}");

    let checkpoint = checkpoint_of(&regressor);
    let back = load_as::<Regressor>(&checkpoint).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.cae.config, regressor.cae.config, "Υ's CAE comes back as it was");
    assert_eq!(value(&back.cae.store, "encoder.weight"), value(&regressor.cae.store, "encoder.weight"));
    assert_eq!(checkpoint_of(&back), checkpoint, "Υ's weights come back");
    assert!(load_as::<Autoencoder>(&checkpoint).is_err());
    assert!(load_as::<Footstepper>(&checkpoint).is_err());
    let checkpoint = checkpoint_of(&stepper);
    let back = load_as::<Footstepper>(&checkpoint).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((back.output_mean, back.output_std), (stepper.output_mean, stepper.output_std));
    assert_eq!(checkpoint_of(&back), checkpoint, "Γ's weights come back");
    assert!(load_as::<Autoencoder>(&checkpoint).is_err());
    assert!(load_as::<Regressor>(&checkpoint).is_err());
}
