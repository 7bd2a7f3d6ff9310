//! Every network: the parameter counts of the spec, gradients of each one-submit training step
//! against finite differences of its own loss (tied weights, the 2015 inverse projection, Υ through
//! a frozen decoder), and Γ's labels and contact function on gaits whose answer is known.

mod common;

use std::f32::consts::PI;

use common::{gpu, seeded};
use manifold_core::ops::adam::Adam;
use manifold_core::{Part, Seed, Shape};
use manifold_model::autoencoder::{Arch, AutoencoderConfig};
use manifold_model::footstepper::{self, Stepping};
use manifold_model::net::{Layer, Objective, Stores, Task, TrainGraph};
use manifold_model::{Autoencoder, Footstepper, Regressor};

#[test]
fn parameter_counts_match_the_spec() {
    let gpu = gpu();
    let count = |arch| Autoencoder::new(gpu, AutoencoderConfig::of(arch), Seed(1)).unwrap().parameter_count();
    assert_eq!(count(Arch::Cae2016), 934_729, "2016 CAE (spec §0 #4)");
    assert_eq!(count(Arch::Cae2016Tied), 256 * 73 * 25 + 256 + 73, "tied 2016 CAE");
    let cae2015 = (64 * 73 * 15 + 64) + (128 * 64 * 15 + 128) + (256 * 128 * 15 + 256);
    assert_eq!(count(Arch::Cae2015), cae2015, "2015 CAE, 64/128/256 filters of width 15");
    let cae = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(1)).unwrap();
    assert_eq!(Regressor::new(gpu, cae, Seed(1)).unwrap().parameter_count(), 716_928, "Υ (spec §0 #6)");
    assert_eq!(Footstepper::new(gpu, Seed(1)).unwrap().parameter_count(), 26_949, "Γ (spec §0 #7)");
}

/// For every trained parameter, the step's gradient against central differences of the step's own
/// loss (same masks: the step counter is rewound; Adam's rate is 0): along the gradient itself, and
/// coordinate by coordinate at the largest entry and at seven seeded ones, so that an error
/// orthogonal to the gradient cannot pass.
fn gradients_match_finite_differences(
    name: &str,
    layers: &[Layer],
    stores: Stores<'_>,
    shape: Shape,
    target: Option<usize>,
    objective: &Objective,
) {
    let gpu = gpu();
    let adam = Adam { lr: 0.0, ..Adam::default() };
    let task = Task { layers, stores, target, objective };
    let mut step = TrainGraph::new(gpu, task, shape, adam, Seed(3)).unwrap();
    step.input().upload(gpu, &seeded(shape.len(), 1)).unwrap();
    if let (Some(channels), Some(t)) = (target, step.target()) {
        t.upload(gpu, &seeded(shape.batch * channels * step.output().shape().frames, 2)).unwrap();
    }
    let loss = |step: &mut TrainGraph| -> f64 {
        step.set_steps(0);
        step.step(gpu, true).unwrap().unwrap().iter().map(|&v| f64::from(v)).sum()
    };
    let store = stores.own;
    for slot in store.slots() {
        loss(&mut step);
        let value = store.download(gpu, Part::Value, &slot.name).unwrap();
        let grad = store.download(gpu, Part::Grad, &slot.name).unwrap();
        let norm = grad.iter().map(|g| f64::from(*g).powi(2)).sum::<f64>().sqrt();
        assert!(norm > 0.0, "{name}: `{}` has no gradient", slot.name);
        let eps = 5e-4;
        let shifted = |sign: f64| -> Vec<f32> {
            value.iter().zip(&grad).map(|(&v, &g)| (f64::from(v) + sign * eps * f64::from(g) / norm) as f32).collect()
        };
        store.upload(gpu, Part::Value, &slot.name, &shifted(1.0)).unwrap();
        let up = loss(&mut step);
        store.upload(gpu, Part::Value, &slot.name, &shifted(-1.0)).unwrap();
        let down = loss(&mut step);
        store.upload(gpu, Part::Value, &slot.name, &value).unwrap();
        let numeric = (up - down) / (2.0 * eps);
        println!("{name} {}: analytic {norm:.6}, numeric {numeric:.6}", slot.name);
        assert!(
            (numeric - norm).abs() <= 0.02 * norm + 1e-4,
            "{name} `{}`: the gradient's length {norm} but the loss changes at {numeric} along it",
            slot.name
        );
        let largest = (0..grad.len()).max_by(|&a, &b| grad[a].abs().total_cmp(&grad[b].abs())).unwrap();
        let biggest = f64::from(grad[largest].abs());
        let mut state = 0x2545_f491_4f6c_dd1du64 ^ slot.len as u64;
        let mut coordinates = vec![largest];
        for _ in 0..7 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            coordinates.push((state % grad.len() as u64) as usize);
        }
        let h = 2e-3;
        for i in coordinates {
            let (above, below) = (value[i] + h as f32, value[i] - h as f32);
            let mut nudged = value.clone();
            nudged[i] = above;
            store.upload(gpu, Part::Value, &slot.name, &nudged).unwrap();
            let up = loss(&mut step);
            nudged[i] = below;
            store.upload(gpu, Part::Value, &slot.name, &nudged).unwrap();
            let down = loss(&mut step);
            store.upload(gpu, Part::Value, &slot.name, &value).unwrap();
            let numeric = (up - down) / (f64::from(above) - f64::from(below));
            let g = f64::from(grad[i]);
            assert!(
                (numeric - g).abs() <= 0.05 * g.abs() + 0.01 * biggest + 1e-5,
                "{name} `{}`[{i}]: the gradient says {g}, the loss changes at {numeric}",
                slot.name
            );
        }
    }
}

#[test]
fn tied_and_2015_autoencoders_have_true_gradients() {
    let gpu = gpu();
    let tied = AutoencoderConfig {
        arch: Arch::Cae2016Tied,
        channels: 5,
        hidden: 7,
        width: 5,
        dropout: 0.25,
        l1: 0.01,
        ..AutoencoderConfig::default()
    };
    let cae2015 = AutoencoderConfig {
        arch: Arch::Cae2015,
        channels: 4,
        hidden: 16,
        width: 3,
        dropout: 0.25,
        l1: 0.05,
        ..AutoencoderConfig::default()
    };
    for (config, frames) in [(tied, 16), (cae2015, 32)] {
        let model = Autoencoder::new(gpu, config, Seed(2)).unwrap();
        let shape = Shape::new(2, config.channels, frames);
        let name = config.arch.name();
        gradients_match_finite_differences(
            name,
            &model.layers(),
            Stores::own(&model.store),
            shape,
            None,
            &model.objective(shape),
        );
    }
}

#[test]
fn the_trajectory_network_learns_through_a_frozen_decoder() {
    let gpu = gpu();
    let config = AutoencoderConfig {
        arch: Arch::Cae2016Tied,
        channels: 9,
        hidden: 8,
        width: 5,
        dropout: 0.25,
        l1: 0.01,
        ..AutoencoderConfig::default()
    };
    let cae = Autoencoder::new(gpu, config, Seed(4)).unwrap();
    let regressor = Regressor::new(gpu, cae, Seed(5)).unwrap();
    let cae = &regressor.cae;
    let frozen_before = cae.store.download(gpu, Part::Value, "encoder.weight").unwrap();
    let shape = Shape::new(2, 7, 16);
    let stores = regressor.stores();
    let layers = regressor.training_layers();
    gradients_match_finite_differences("regressor", &layers, stores, shape, Some(9), &regressor.objective());
    // A real step (lr > 0) moves Υ and leaves the decoder as it was.
    let objective = regressor.objective();
    let task = Task { layers: &layers, stores, target: Some(9), objective: &objective };
    let mut step = TrainGraph::new(gpu, task, shape, Adam::default(), Seed(1)).unwrap();
    let before = regressor.store.download(gpu, Part::Value, "layer1.weight").unwrap();
    step.step(gpu, true).unwrap();
    assert_ne!(regressor.store.download(gpu, Part::Value, "layer1.weight").unwrap(), before, "Υ did not move");
    assert_eq!(cae.store.download(gpu, Part::Value, "encoder.weight").unwrap(), frozen_before, "the decoder moved");
}

#[test]
fn the_footstepper_step_has_true_gradients() {
    let gpu = gpu();
    let f = Footstepper::new(gpu, Seed(6)).unwrap();
    let shape = Shape::new(2, 3, 64);
    gradients_match_finite_differences("footstepper", &f.layers, Stores::own(&f.store), shape, Some(5), &f.objective());
}

/// Contacts `(4, frames)` in {0, 1}: each foot down for `down` of every `period` frames, the right
/// foot half a period behind the left.
fn gait_contacts(frames: usize, period: usize, down: usize) -> Vec<f32> {
    let mut c = vec![0.0; 4 * frames];
    for j in 0..4 {
        let shift = if j >= 2 { period / 2 } else { 0 };
        for t in 0..frames {
            c[j * frames + t] = if (t + shift) % period < down { 1.0 } else { 0.0 };
        }
    }
    c
}

#[test]
fn labels_give_the_phase_step_and_duty_factor_of_a_regular_gait() {
    // 40-frame cycles, 24 frames down: stance 24 and swing 16 frames, both within (10, 60).
    let frames = 400;
    let labels = footstepper::labels(&gait_contacts(frames, 40, 24), footstepper::FALLBACK_STEP);
    let omega = &labels[..frames];
    // A phase between changes k frames apart advances by π/k: π/24 per stance frame, π/16 per
    // swing frame, averaged over the four feet. Both feet are in stance 8 frames a cycle.
    let middle = &omega[100..300];
    let (stance, swing) = (PI / 24.0, PI / 16.0);
    assert!(middle.iter().all(|&w| w >= stance - 1e-5 && w <= swing + 1e-5), "ω outside [π/24, π/16]: {middle:?}");
    let together = middle.iter().filter(|&&w| (w - stance).abs() < 1e-5).count();
    assert_eq!(together, 8 * middle.len() / 40, "frames with every foot in stance");
    for j in 0..4 {
        let tau = &labels[(1 + j) * frames..(2 + j) * frames];
        // Far from the ends the ±100-frame window holds 5 whole cycles (plus one frame): duty 0.6.
        let duty = tau[200] / PI;
        assert!((duty - 0.6).abs() < 0.01, "τ_{j}/π at frame 200 is {duty}, the duty factor is 0.6");
    }
    // A window without steps (standing) takes the fallback phase step, and τ = π·100/101.
    let standing = footstepper::labels(&vec![1.0; 4 * 100], footstepper::FALLBACK_STEP);
    assert!(standing[..100].iter().all(|&w| w == footstepper::FALLBACK_STEP));
    assert!((standing[100] - PI * 100.0 / 101.0).abs() < 1e-6);
}

#[test]
fn the_contact_function_steps_at_the_gait_it_is_given() {
    let frames = 6000;
    // ω = π/30: a full cycle every 60 frames; τ = π/2 for a duty factor of one half.
    let mut gait = vec![PI / 30.0; frames];
    gait.extend(std::iter::repeat_n(PI / 2.0, 4 * frames));
    let contacts = footstepper::contacts(&gait, Stepping::default());
    for j in 0..4 {
        let row = &contacts[j * frames..(j + 1) * frames];
        let on = row.iter().filter(|&&c| c > 0.0).count() as f32 / frames as f32;
        assert!((on - 0.5).abs() < 0.01, "foot {j} down {on} of the time, expected 0.5");
        let steps = row.windows(2).filter(|w| w[0] < 0.0 && w[1] > 0.0).count();
        assert!((99..=101).contains(&steps), "foot {j} stepped {steps} times in 100 cycles");
    }
    // The right heel is half a cycle out of phase with the left.
    let both = (0..frames).filter(|&t| contacts[t] > 0.0 && contacts[2 * frames + t] > 0.0).count();
    assert!(both < frames / 50, "the heels are down together on {both} frames");
    // α = 1.25 gives a quarter more steps; β = 0.2 shorter contacts.
    let faster = footstepper::contacts(&gait, Stepping { alpha: 1.25, beta: 0.0 });
    let steps = faster[..frames].windows(2).filter(|w| w[0] < 0.0 && w[1] > 0.0).count();
    assert!((124..=126).contains(&steps), "α 1.25 gave {steps} steps");
    let shorter = footstepper::contacts(&gait, Stepping { alpha: 1.0, beta: 0.2 });
    let on = shorter[..frames].iter().filter(|&&c| c > 0.0).count() as f32 / frames as f32;
    // sin φ > 0.2 for (π − 2 asin 0.2) / 2π = 0.436 of a cycle: 27 of its 60 frames.
    assert!((0.42..=0.45).contains(&on), "β 0.2 left the foot down {on} of the time");
}
