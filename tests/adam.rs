//! Adam over the flat parameter store against the reference, several steps with bias correction.

mod common;

use common::{assert_close, gpu, seeded};
use manifold_core::ops::adam::{self, Adam};
use manifold_core::reference;
use manifold_core::{ParamStore, Part};

#[test]
fn gpu_matches_reference_over_steps() {
    let gpu = gpu();
    let store = ParamStore::new(gpu, &[("a.weight", 1000), ("a.bias", 7), ("b.weight", 333)]).unwrap();
    let adam = Adam { lr: 0.01, ..Adam::default() };
    let names = ["a.weight", "a.bias", "b.weight"];
    let mut state: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let len = store.slot(name).unwrap().len;
        let value = seeded(len, i as u64);
        store.upload(gpu, Part::Value, name, &value).unwrap();
        state.push((value, vec![0.0; len], vec![0.0; len]));
    }
    let op = adam::step(gpu, adam, &store, 1).unwrap();
    for t in 1..=5u64 {
        op.set_params(gpu, &adam.params(store.len(), t));
        for (i, name) in names.iter().enumerate() {
            let grad = seeded(state[i].0.len(), 100 * t + i as u64);
            store.upload(gpu, Part::Grad, name, &grad).unwrap();
            let (value, m, v) = &mut state[i];
            reference::adam::step(adam, t, value, &grad, m, v);
        }
        gpu.run([&op]).unwrap();
    }
    for (i, name) in names.iter().enumerate() {
        let got = store.download(gpu, Part::Value, name).unwrap();
        assert_close(&format!("adam {name}"), &got, &state[i].0, 1e-6, 1e-5);
        let got = store.download(gpu, Part::SecondMoment, name).unwrap();
        assert_close(&format!("adam v {name}"), &got, &state[i].2, 1e-9, 1e-5);
    }
}

#[test]
fn first_step_moves_each_parameter_by_the_learning_rate() {
    // With bias correction at t = 1, m/c1 = g and v/c2 = g^2, so every step is lr * sign(g).
    let adam = Adam { lr: 0.01, ..Adam::default() };
    let mut p = vec![1.0, 1.0, 1.0];
    let (mut m, mut v) = (vec![0.0; 3], vec![0.0; 3]);
    reference::adam::step(adam, 1, &mut p, &[0.5, -3.0, 1e-3], &mut m, &mut v);
    assert_close("adam first step", &p, &[0.99, 1.01, 0.99], 1e-6, 0.0);
}
