//! The editing engine: the folded decoder against the unfolded one and against the model's own
//! inference, the composed cost's gradient with respect to H against finite differences, the GPU
//! graph against that reference, and an edit that puts sliding feet back on the ground.

mod common;

use common::{assert_close, assert_gradient, gpu, seeded, shared_file};
use manifold_core::ops::gram::GramScale;
use manifold_core::ops::pin::{Pin, Space};
use manifold_core::{Seed, Shape, Tensor};
use manifold_editor::{Cost, Decoder, EDIT_ADAM, EditGraph, Encoder, Statistics, Term, cost, reference};
use manifold_model::Network;
use manifold_model::autoencoder::{Arch, Autoencoder, AutoencoderConfig};
use manifold_motion::features::{self, Quirks};
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::{canonical, metrics, synth};

const HIDDEN: usize = 12;
const FRAMES: usize = 38;

fn small(arch: Arch) -> Autoencoder {
    let config = AutoencoderConfig { arch, hidden: HIDDEN, ..AutoencoderConfig::of(arch) };
    Autoencoder::new(gpu(), config, Seed(3)).unwrap()
}

fn statistics() -> (Vec<f32>, Vec<f32>) {
    let mean = seeded(CHANNELS, 1).iter().map(|v| 5.0 * v).collect();
    let std = seeded(CHANNELS, 2).iter().map(|v| 1.0 + 0.5 * v).collect();
    (mean, std)
}

#[test]
fn folded_decoder_matches_the_models_own_inference() {
    let gpu = gpu();
    for arch in [Arch::Cae2016, Arch::Cae2016Tied] {
        let model = small(arch);
        // Make the decoder bias count too.
        let bias = seeded(CHANNELS, 9);
        model.store.upload(gpu, manifold_core::Part::Value, manifold_model::autoencoder::DECODER_BIAS, &bias).unwrap();
        let decoder = Decoder::of(gpu, &model).unwrap();
        let h = seeded(HIDDEN * FRAMES / 2, 4);
        let ht = Tensor::from_slice(gpu, Shape::new(1, HIDDEN, FRAMES / 2), &h).unwrap();
        let want = model.decode(gpu, &ht).unwrap().download(gpu).unwrap();
        let (mean, std) = (vec![0.0; CHANNELS], vec![1.0; CHANNELS]);
        assert_close(
            &format!("{arch:?} unfolded reference"),
            &reference::decode(&decoder, &mean, &std, &h, FRAMES),
            &want,
            1e-4,
            1e-3,
        );
        let cost = Cost::of(vec![Term::Trajectory { target: vec![0.0; 3 * FRAMES] }], Quirks::Corrected);
        let graph =
            EditGraph::new(gpu, &decoder.fold(), Statistics { mean: &mean, std: &std }, &h, FRAMES, &cost, EDIT_ADAM)
                .unwrap();
        let got = graph.motion(gpu).unwrap(); // frame-major
        let got: Vec<f32> =
            (0..CHANNELS).flat_map(|c| (0..FRAMES).map(move |t| (c, t))).map(|(c, t)| got[t * CHANNELS + c]).collect();
        assert_close(&format!("{arch:?} folded on the GPU"), &got, &want, 1e-4, 1e-3);
    }
    let refused = Decoder::of(gpu, &small(Arch::Cae2015)).unwrap_err().to_string();
    assert!(refused.contains("cae2015"), "{refused}");
}

#[test]
fn the_editors_encoder_matches_the_models_own_inference() {
    let gpu = gpu();
    for arch in [Arch::Cae2016, Arch::Cae2016Tied] {
        let model = small(arch);
        let bias = seeded(HIDDEN, 11);
        model.store.upload(gpu, manifold_core::Part::Value, manifold_model::autoencoder::ENCODER_BIAS, &bias).unwrap();
        let encoder = Encoder::of(gpu, &model).unwrap();
        let (mean, std) = statistics();
        let v: Vec<f32> =
            seeded(CHANNELS * FRAMES, 12).iter().enumerate().map(|(i, x)| 3.0 * x + mean[i / FRAMES]).collect();
        let x: Vec<f32> = v.iter().enumerate().map(|(i, &v)| (v - mean[i / FRAMES]) / std[i / FRAMES]).collect();
        let xt = Tensor::from_slice(gpu, Shape::new(1, CHANNELS, FRAMES), &x).unwrap();
        let want = model.encode(gpu, &xt).unwrap().download(gpu).unwrap();
        let got = reference::encode(&encoder, &mean, &std, &v, FRAMES);
        assert!(want.iter().any(|&h| h > 0.1) && want.contains(&0.0), "ReLU both ways");
        assert_close(&format!("{arch:?} encoder"), &got, &want, 1e-4, 1e-3);
    }
    let refused = Encoder::of(gpu, &small(Arch::Cae2015)).unwrap_err().to_string();
    assert!(refused.contains("cae2015"), "{refused}");
}

fn every_term(v: &[f32], h: &[f32], encoder: Encoder) -> Cost {
    // Targets near the decoded motion, so each term is neither zero nor huge.
    let channel = |c: usize, t: usize| v[c * FRAMES + t];
    let contacts: Vec<f32> = seeded(4 * FRAMES, 5).iter().map(|&x| if x > -0.3 { 1.0 } else { 0.0 }).collect();
    let target: Vec<f32> =
        layout::ROOT_MOTION.flat_map(|c| (0..FRAMES).map(move |t| (c, t))).map(|(c, t)| channel(c, t) + 0.3).collect();
    let lengths: Vec<f32> = cost::canonical_lengths();
    let hand = layout::joint(canonical::joint::RIGHT_HAND).start;
    let pins = vec![
        Pin { channel: hand, space: Space::World, first: 10, last: 20, target: [1.0, 2.0, 3.0], weight: 1.0 },
        Pin {
            channel: hand,
            space: Space::Local { relative: Some(3) },
            first: 0,
            last: 5,
            target: [0.5, 0.0, 0.5],
            weight: 2.0,
        },
    ];
    let content: Vec<f32> = h.iter().map(|x| x * 0.5).collect();
    // Known values near the motion, a third of them lost (weight 0) and the rest weighted unevenly.
    let known: Vec<f32> = v.iter().zip(seeded(v.len(), 9)).map(|(x, n)| x + 0.2 * n).collect();
    let weights: Vec<f32> = seeded(v.len(), 10).iter().map(|&x| if x < -0.33 { 0.0 } else { 1.0 + x }).collect();
    let half = FRAMES / 2;
    let style =
        manifold_core::reference::gram::forward(GramScale::PerFrame, 1, HIDDEN, half, &seeded(HIDDEN * half, 8));
    Cost {
        terms: vec![
            (1.0, Term::FootSliding { contacts }),
            (0.5, Term::BoneLengths { lengths }),
            (2.0, Term::Trajectory { target }),
            (0.3, Term::Pins(pins)),
            (1.5, Term::Content { hidden: content }),
            (0.2, Term::Style { gram: style.clone(), scale: GramScale::PerFrame }),
            (0.7, Term::Known { target: known, weights }),
            // Recorded first on the GPU (its gradient overwrites dV), listed last here.
            (0.4, Term::DecodedStyle { gram: style, scale: GramScale::PerFrame, encoder }),
        ],
    }
}

#[test]
fn editor_gradient_matches_finite_differences_and_the_gpu() {
    let gpu = gpu();
    let model = small(Arch::Cae2016);
    let decoder = Decoder::of(gpu, &model).unwrap();
    let (mean, std) = statistics();
    let h: Vec<f32> = seeded(HIDDEN * FRAMES / 2, 6).iter().map(|x| x.abs()).collect();
    let v = reference::decode(&decoder, &mean, &std, &h, FRAMES);
    let encoder = Encoder::of(gpu, &model).unwrap();
    let c = every_term(&v, &h, encoder);
    let (values, dh) = reference::cost(&decoder, &mean, &std, &h, FRAMES, &c);
    let total = |h: &[f32]| reference::cost(&decoder, &mean, &std, h, FRAMES, &c).0.iter().map(|&x| f64::from(x)).sum();
    assert_gradient("dCost/dH through the decoder", total, &h, &dh, 228);

    let graph =
        EditGraph::new(gpu, &decoder.fold(), Statistics { mean: &mean, std: &std }, &h, FRAMES, &c, EDIT_ADAM).unwrap();
    assert_eq!(
        graph.term_names(),
        ["foot_sliding", "bone_lengths", "trajectory", "pins", "content", "style", "known", "decoded_style"]
    );
    assert_close("cost terms on the GPU", &graph.cost(gpu).unwrap(), &values, 1e-4, 1e-3);
    let scale = dh.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    assert_close("dCost/dH on the GPU", &graph.gradient(gpu).unwrap(), &dh, 1e-4 * scale, 2e-3);
}

/// The decoded style alone and beside a term recorded after it: its gradient runs back through the
/// encoder (conv, ReLU, pool), the decoder's output and the decoder, and must not be overwritten.
#[test]
fn decoded_style_gradient_matches_finite_differences_and_the_gpu() {
    let gpu = gpu();
    let model = small(Arch::Cae2016);
    let decoder = Decoder::of(gpu, &model).unwrap();
    let encoder = Encoder::of(gpu, &model).unwrap();
    let (mean, std) = statistics();
    let h: Vec<f32> = seeded(HIDDEN * FRAMES / 2, 13).iter().map(|x| x.abs()).collect();
    let v = reference::decode(&decoder, &mean, &std, &h, FRAMES);
    let encoded = reference::encode(&encoder, &mean, &std, &v, FRAMES);
    let half = FRAMES / 2;
    let own = manifold_core::reference::gram::forward(GramScale::PerFrame, 1, HIDDEN, half, &encoded);
    let style = own.iter().map(|g| 0.5 * g).collect::<Vec<f32>>();
    let term = Term::DecodedStyle { gram: style, scale: GramScale::PerFrame, encoder };
    let target: Vec<f32> =
        layout::ROOT_MOTION.flat_map(|c| v[c * FRAMES..][..FRAMES].to_vec()).map(|x| x + 0.3).collect();
    let alone = Cost { terms: vec![(100.0, term.clone())] };
    let beside = Cost { terms: vec![(0.01, Term::Trajectory { target }), (100.0, term)] };
    for (what, c) in [("alone", alone), ("after a trajectory", beside)] {
        let (values, dh) = reference::cost(&decoder, &mean, &std, &h, FRAMES, &c);
        assert!(values.iter().all(|&x| x > 1e-3), "{what}: every term counts: {values:?}");
        let total =
            |h: &[f32]| reference::cost(&decoder, &mean, &std, h, FRAMES, &c).0.iter().map(|&x| f64::from(x)).sum();
        assert_gradient(&format!("decoded style {what}: dCost/dH"), total, &h, &dh, 228);
        let graph =
            EditGraph::new(gpu, &decoder.fold(), Statistics { mean: &mean, std: &std }, &h, FRAMES, &c, EDIT_ADAM)
                .unwrap();
        assert_close(&format!("decoded style {what}: cost on the GPU"), &graph.cost(gpu).unwrap(), &values, 1e-5, 1e-3);
        let scale = dh.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert_close(
            &format!("decoded style {what}: dCost/dH on the GPU"),
            &graph.gradient(gpu).unwrap(),
            &dh,
            1e-4 * scale,
            2e-3,
        );
    }
    let two = Cost {
        terms: vec![
            (
                1.0,
                Term::DecodedStyle {
                    gram: own.clone(),
                    scale: GramScale::PerFrame,
                    encoder: Encoder::of(gpu, &model).unwrap()
                }
            );
            2
        ],
    };
    let refused =
        EditGraph::new(gpu, &decoder.fold(), Statistics { mean: &mean, std: &std }, &h, FRAMES, &two, EDIT_ADAM);
    assert!(refused.err().unwrap().to_string().contains("one decoded-style term"));
}

#[test]
fn iterations_lower_the_cost_and_repeat_bit_for_bit() {
    let gpu = gpu();
    let model = small(Arch::Cae2016Tied);
    let unfolded = Decoder::of(gpu, &model).unwrap();
    let decoder = unfolded.fold();
    let (mean, std) = statistics();
    let h: Vec<f32> = seeded(HIDDEN * FRAMES / 2, 7).iter().map(|x| x.abs()).collect();
    let encoder = Encoder::of(gpu, &model).unwrap();
    let c = every_term(&reference::decode(&unfolded, &mean, &std, &h, FRAMES), &h, encoder);
    let sum = |v: &[f32]| v.iter().sum::<f32>();
    let run = || {
        let mut graph =
            EditGraph::new(gpu, &decoder, Statistics { mean: &mean, std: &std }, &h, FRAMES, &c, EDIT_ADAM).unwrap();
        let start = graph.cost(gpu).unwrap();
        let trace = graph.run(gpu, 120, 40).unwrap();
        (start, trace, graph.hidden(gpu).unwrap(), graph.cost(gpu).unwrap())
    };
    let (start, trace, h1, end) = run();
    assert_eq!(trace.iter().map(|p| p.iteration).collect::<Vec<_>>(), [40, 80, 120]);
    assert_eq!(trace[2].terms, end, "the last trace point is the final cost");
    assert!(sum(&end) < 0.8 * sum(&start), "cost {} at the start, {} after 120 iterations", sum(&start), sum(&end));
    let totals: Vec<f32> = trace.iter().map(|p| sum(&p.terms)).collect();
    assert!(totals.windows(2).all(|w| w[1] < w[0]), "the cost falls at every trace point: {totals:?}");
    let (_, trace2, h2, _) = run();
    assert_eq!(trace, trace2, "the trace repeats");
    assert_eq!(h1, h2, "the hidden units repeat bit for bit");
}

#[test]
fn editing_puts_sliding_feet_back_on_the_ground() {
    let test = "editor::editing_puts_sliding_feet_back_on_the_ground";
    let Some(network) = shared_file(test, "data/holden-release/network_core.npz") else { return };
    let preprocess = shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let gpu = gpu();
    let checkpoint = manifold_model::holden::import_core(&network, &preprocess).unwrap();
    let model = Autoencoder::from_checkpoint(gpu, &checkpoint, &network).unwrap();
    let (mean, std) = (&checkpoint.mean, &checkpoint.std);
    // A synthetic walk whose planted feet are known, then the feet dragged along on every frame.
    let walk = synth::walk(synth::Gait { seconds: 4.0, ..synth::Gait::walk(20.0, 0.2) });
    let clean = features::extract(&walk.motion, Quirks::Original).data;
    let frames = (clean.len() / CHANNELS) & !1;
    let clean = clean[..frames * CHANNELS].to_vec();
    let mut slid = clean.clone();
    for t in 0..frames {
        for &j in &layout::CONTACT_JOINTS {
            let c = layout::joint(j).start;
            slid[t * CHANNELS + c] += 0.8 * (t as f32 * 0.21).sin();
            slid[t * CHANNELS + c + 2] += 0.8 * (t as f32 * 0.13).cos();
        }
    }
    let planted: Vec<f32> = (0..4)
        .flat_map(|k| (0..frames).map(move |t| (k, t)))
        .map(|(k, t)| f32::from(u8::from(walk.contacts[t][k])))
        .collect();
    // Known contacts into the reference the skating is measured on.
    let mut labelled = clean.clone();
    for t in 0..frames {
        for k in 0..4 {
            labelled[t * CHANNELS + layout::CONTACTS.start + k] = planted[k * frames + t];
        }
    }
    let skate = |data: &[f32]| metrics::foot_skate(&labelled, data);
    assert!(skate(&clean) < 0.05, "the synthetic walk's planted feet stay put: {}", skate(&clean));

    let mut x = vec![0.0f32; CHANNELS * frames];
    for t in 0..frames {
        for c in 0..CHANNELS {
            x[c * frames + t] = (slid[t * CHANNELS + c] - mean[c]) / std[c];
        }
    }
    let h0 = model
        .encode(gpu, &Tensor::from_slice(gpu, Shape::new(1, CHANNELS, frames), &x).unwrap())
        .unwrap()
        .download(gpu)
        .unwrap();
    let trajectory: Vec<f32> = layout::ROOT_MOTION
        .flat_map(|c| (0..frames).map(move |t| (c, t)))
        .map(|(c, t)| clean[t * CHANNELS + c])
        .collect();
    let terms = vec![
        Term::FootSliding { contacts: planted },
        Term::BoneLengths { lengths: cost::canonical_lengths() },
        Term::Trajectory { target: trajectory },
    ];
    let decoder = Decoder::of(gpu, &model).unwrap().fold();
    let mut graph = EditGraph::new(
        gpu,
        &decoder,
        Statistics { mean, std },
        &h0,
        frames,
        &Cost::of(terms, Quirks::Original),
        EDIT_ADAM,
    )
    .unwrap();
    let projected = graph.motion(gpu).unwrap();
    let before = graph.cost(gpu).unwrap();
    graph.run(gpu, 250, 0).unwrap();
    let after = graph.cost(gpu).unwrap();
    let edited = graph.motion(gpu).unwrap();
    for ((name, b), a) in graph.term_names().iter().zip(&before).zip(&after) {
        assert!(a < b, "{name}: {b} before, {a} after editing");
    }
    let (was, now) = (skate(&projected), skate(&edited));
    assert!(skate(&slid) > 5.0 * skate(&clean) && was > 0.05, "the injected sliding shows: {}, {was}", skate(&slid));
    assert!(
        now < 0.25 * was && now < 2.0 * skate(&clean).max(0.005),
        "planted feet restored: skating {} injected, {was} projected, {now} edited",
        skate(&slid)
    );
}
