//! The autoencoder's one-submit training step: equal to the composed CPU reference, able to learn,
//! replayable bit for bit, and stopping on a non-finite loss.

mod common;

use common::{assert_close, gpu, seeded};
use manifold_core::ops::adam::Adam;
use manifold_core::{Error, Gpu, Part, Seed, Shape, Tensor};
use manifold_model::autoencoder::step_seeds;
use manifold_model::autoencoder::{DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};
use manifold_model::reference::{self, Weights};
use manifold_model::{Autoencoder, AutoencoderConfig};
use manifold_motion::layout;

fn weights(gpu: &Gpu, model: &Autoencoder, part: Part) -> Weights {
    let get = |name| model.store.download(gpu, part, name).unwrap();
    Weights {
        encoder_weight: get(ENCODER_WEIGHT),
        encoder_bias: get(ENCODER_BIAS),
        decoder_weight: get(DECODER_WEIGHT),
        decoder_bias: get(DECODER_BIAS),
    }
}

#[test]
fn released_shape_has_the_released_parameter_count() {
    let model = Autoencoder::new(gpu(), AutoencoderConfig::default(), Seed(1)).unwrap();
    assert_eq!(model.parameter_count(), 934_729);
}

#[test]
fn train_step_matches_reference() {
    let config = AutoencoderConfig {
        channels: 5,
        hidden: 11,
        width: 5,
        dropout: 0.25,
        l1: 0.01,
        ..AutoencoderConfig::default()
    };
    train_step_matches_reference_for(config);
}

/// The same with the input dropout sparing the root-motion channels of the 73-channel layout.
#[test]
fn train_step_sparing_the_root_motion_matches_reference() {
    let config = AutoencoderConfig { hidden: 11, width: 5, spare_root_motion: true, ..AutoencoderConfig::default() };
    train_step_matches_reference_for(config);
    // And the reference does spare them: the root's motion reaches the encoder as it is, every
    // other channel loses about a quarter of its values.
    let model = Autoencoder::new(gpu(), config, Seed(1)).unwrap();
    let x = seeded(3 * 73 * 16, 8);
    let dropped =
        reference::forward(config, &weights(gpu(), &model, Part::Value), 3, 16, &x, step_seeds(Seed(1), 1)).dropped;
    let (mut root, mut lost) = (0, 0);
    for (i, (a, b)) in dropped.iter().zip(&x).enumerate() {
        if layout::ROOT_MOTION.contains(&(i / 16 % 73)) {
            assert_eq!(a.to_bits(), b.to_bits(), "element {i}: a root-motion channel, spared");
            root += 1;
        } else {
            lost += usize::from(*a == 0.0);
        }
    }
    assert_eq!(root, 3 * 3 * 16);
    let rate = lost as f32 / (x.len() - root) as f32;
    assert!((0.2..0.3).contains(&rate), "the other channels lost {rate} of their values");
}

/// One GPU step of `config` on a batch of 3 × 16 frames against [`reference::step`]: the loss terms,
/// every gradient and Adam's first move.
fn train_step_matches_reference_for(config: AutoencoderConfig) {
    let gpu = gpu();
    let shape = Shape::new(3, config.channels, 16);
    let seed = Seed(42);
    let model = Autoencoder::new(gpu, config, seed).unwrap();
    let mut step = model.train_step(gpu, shape, Adam::default(), seed).unwrap();
    let x = seeded(shape.len(), 7);
    step.input().upload(gpu, &x).unwrap();
    let before = weights(gpu, &model, Part::Value);
    let losses = step.step(gpu, true).unwrap().unwrap();
    let (want_losses, want_grads) = reference::step(config, &before, 3, 16, &x, step_seeds(seed, 1));
    assert_close("loss terms", &losses, &want_losses, 1e-6, 1e-4);
    let grads = weights(gpu, &model, Part::Grad);
    assert_close("encoder weight grad", &grads.encoder_weight, &want_grads.encoder_weight, 1e-5, 1e-3);
    assert_close("encoder bias grad", &grads.encoder_bias, &want_grads.encoder_bias, 1e-5, 1e-3);
    assert_close("decoder weight grad", &grads.decoder_weight, &want_grads.decoder_weight, 1e-5, 1e-3);
    assert_close("decoder bias grad", &grads.decoder_bias, &want_grads.decoder_bias, 1e-5, 1e-3);
    // Adam's first step moves each parameter by lr * g / (|g| + eps): lr * sign(g) wherever the
    // gradient is well above eps, and not at all where it is zero.
    let after = weights(gpu, &model, Part::Value);
    let lr = Adam::default().lr;
    let tensors = [
        ("encoder weight", &before.encoder_weight, &after.encoder_weight, &grads.encoder_weight),
        ("encoder bias", &before.encoder_bias, &after.encoder_bias, &grads.encoder_bias),
        ("decoder weight", &before.decoder_weight, &after.decoder_weight, &grads.decoder_weight),
        ("decoder bias", &before.decoder_bias, &after.decoder_bias, &grads.decoder_bias),
    ];
    for (name, before, after, grads) in tensors {
        let mut moved = 0;
        for (i, ((b, a), g)) in before.iter().zip(after).zip(grads).enumerate() {
            let want = -lr * g / (g.abs() + Adam::default().eps);
            let rounding = 4.0 * f32::EPSILON * b.abs().max(a.abs());
            assert!(((a - b) - want).abs() <= 1e-4 * lr + rounding, "{name}[{i}]: moved {} for g = {g}", a - b);
            moved += usize::from(g.abs() > 1e-6 && ((a - b).abs() - lr).abs() <= 1e-3 * lr + rounding);
        }
        assert!(moved * 10 >= before.len() * 9, "{name}: only {moved} of {} moved by lr", before.len());
    }
}

/// Smooth fixed data: per channel a sine of its own frequency and phase.
fn fixed_data(shape: Shape) -> Vec<f32> {
    let mut x = Vec::with_capacity(shape.len());
    for n in 0..shape.batch {
        for c in 0..shape.channels {
            for t in 0..shape.frames {
                let f = 0.05 + 0.03 * c as f32 + 0.01 * n as f32;
                x.push((f * t as f32 + c as f32).sin());
            }
        }
    }
    x
}

fn train(seed: Seed) -> (f32, f32, Vec<u32>) {
    let gpu = gpu();
    let config =
        AutoencoderConfig { channels: 8, hidden: 32, width: 5, dropout: 0.1, l1: 0.01, ..AutoencoderConfig::default() };
    let shape = Shape::new(4, 8, 32);
    let model = Autoencoder::new(gpu, config, seed).unwrap();
    let x = fixed_data(shape);
    let input = Tensor::from_slice(gpu, shape, &x).unwrap();
    let eval = |model: &Autoencoder| {
        let y = model.reconstruct(gpu, &input).unwrap().download(gpu).unwrap();
        manifold_core::reference::mse::forward(1.0, &y, &x)
    };
    let initial = eval(&model);
    let mut step = model.train_step(gpu, shape, Adam { lr: 0.005, ..Adam::default() }, seed).unwrap();
    step.input().upload(gpu, &x).unwrap();
    let mut sequence = Vec::new();
    for _ in 0..200 {
        let losses = step.step(gpu, true).unwrap().unwrap();
        sequence.push(losses[0].to_bits());
    }
    (initial, eval(&model), sequence)
}

#[test]
fn two_hundred_steps_cut_the_mse_tenfold_and_replay_exactly() {
    let (initial, trained, sequence) = train(Seed(3));
    println!("MSE {initial} -> {trained} after 200 steps");
    assert!(trained * 10.0 <= initial, "MSE went from {initial} to {trained}, less than a tenfold cut");
    let (_, _, again) = train(Seed(3));
    assert_eq!(sequence, again, "the same seed must give the same loss sequence, bit for bit");
    let (_, _, other) = train(Seed(4));
    assert_ne!(sequence, other, "another seed must give another sequence");
}

#[test]
fn a_non_finite_loss_stops_with_the_step() {
    let gpu = gpu();
    let config =
        AutoencoderConfig { channels: 4, hidden: 8, width: 3, dropout: 0.0, l1: 0.0, ..AutoencoderConfig::default() };
    let shape = Shape::new(1, 4, 8);
    let model = Autoencoder::new(gpu, config, Seed(1)).unwrap();
    let mut step = model.train_step(gpu, shape, Adam::default(), Seed(1)).unwrap();
    let mut x = vec![0.5; shape.len()];
    x[3] = f32::NAN;
    step.input().upload(gpu, &x).unwrap();
    let error = step.step(gpu, true).expect_err("NaN input must stop training");
    assert!(matches!(error, Error::NonFiniteLoss { step: 1, .. }), "{error:?}");
    assert!(error.to_string().contains("lower the learning rate"), "{error}");
}
