//! The foot-contact network Γ ("footstepper"; Holden, Saito, Komura 2016 §5.1; spec §1.5, §1.8, §1.9):
//! root motion in, a gait out, turned into foot contacts by the contact function F(ω, τ).
//!
//! ```text
//! Γ:  Dropout(0.1) → Conv(3→64, w65) → ReLU → Dropout(0.1) → Conv(64→5, w45)      linear output
//! ```
//!
//! Its input is the root motion (vx, vz, ω) normalised with the CAE's statistics; its output,
//! normalised with its own, is [ω (phase step, rad/frame), τ_LH, τ_LT, τ_RH, τ_RT] (duty factor × π).
//! 26,949 parameters.

use std::f64::consts::PI;
use std::path::Path;

use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::dropout::Dropout;
use manifold_core::{Gpu, ParamStore, Result, Seed, Shape, Tensor};
use manifold_motion::dataset::Dataset;
use manifold_motion::layout;

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::net::{self, Layer, Objective, Store, Stores};
use crate::network::{self, Network, Targets};

/// The feature channels Γ reads.
pub const INPUTS: std::ops::Range<usize> = layout::ROOT_MOTION;
/// Outputs: ω then the four τ, in contact-channel order.
pub const OUTPUTS: usize = 5;
/// Training dropout (spec §1.8).
pub const DROPOUT: f32 = 0.1;
/// The original's per-layer L1 factor and its nesting (7 layers; spec §1.6).
pub const L1: f32 = 0.01;
pub const L1_LAYERS: f32 = 7.0;

/// The phase step a window with no usable stance or swing phase is labelled with: the released
/// model's mean ω (rad/frame at 60 fps; spec §0 #12), a half cycle of about 24 frames.
pub const FALLBACK_STEP: f32 = 0.1284;

/// The phase offsets of the contact function: left heel, left toe, right heel, right toe. The right
/// foot is half a cycle out of phase, and each toe lags its heel by 0.1 rad (spec §1.9).
pub const OFFSETS: [f64; 4] = [0.0, -0.1, PI, PI - 0.1];

pub struct Footstepper {
    pub layers: Vec<Layer>,
    pub store: ParamStore,
    /// The output normalisation: `gait = output * output_std + output_mean`.
    pub output_mean: [f32; OUTPUTS],
    pub output_std: [f32; OUTPUTS],
}

pub fn layers(dropout: f32) -> Vec<Layer> {
    vec![
        Layer::Dropout(Dropout::new(dropout)),
        Layer::conv(Conv1d { c_in: INPUTS.len(), c_out: 64, width: 65 }, "layer1", Store::Own),
        Layer::Act(Activation::Relu),
        Layer::Dropout(Dropout::new(dropout)),
        Layer::conv(Conv1d { c_in: 64, c_out: OUTPUTS, width: 45 }, "layer2", Store::Own),
    ]
}

impl Footstepper {
    /// A fresh network: Glorot-uniform weights from `seed`, zero biases, identity output statistics.
    pub fn new(gpu: &Gpu, seed: Seed) -> Result<Self> {
        let layers = layers(DROPOUT);
        let store = net::store_for(gpu, &layers)?;
        crate::init::initialise(gpu, &store, &layers, seed)?;
        Ok(Footstepper { layers, store, output_mean: [0.0; OUTPUTS], output_std: [1.0; OUTPUTS] })
    }

    pub fn objective(&self) -> Objective {
        Objective::weight_penalty(&self.layers, L1, L1_LAYERS)
    }

    /// Γ at inference on normalised root motion `(batch, 3, frames)`: the normalised output.
    pub fn forward(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        net::infer(gpu, &self.layers, Stores::own(&self.store), x)
    }

    /// The gait `(5, frames)` of one normalised trajectory `(3, frames)`, de-normalised.
    pub fn gait(&self, gpu: &Gpu, trajectory: &[f32]) -> Result<Vec<f32>> {
        let frames = trajectory.len() / INPUTS.len();
        let x = Tensor::from_slice(gpu, Shape::new(1, INPUTS.len(), frames), trajectory)?;
        let mut y = self.forward(gpu, &x)?.download(gpu)?;
        for (i, v) in y.iter_mut().enumerate() {
            let c = i / frames;
            *v = *v * self.output_std[c] + self.output_mean[c];
        }
        Ok(y)
    }

    pub fn parameter_count(&self) -> usize {
        self.store.parameter_count()
    }
}

/// The checkpoint metadata keys of the output normalisation.
pub const MEAN_KEY: &str = "output_mean";
pub const STD_KEY: &str = "output_std";

/// Output statistics as checkpoint metadata: comma-separated, each f32 in its shortest exact form.
pub fn format_statistics(values: &[f32]) -> String {
    values.iter().map(f32::to_string).collect::<Vec<_>>().join(",")
}

/// The inverse of [`format_statistics`]; None unless the text is exactly [`OUTPUTS`] numbers.
pub fn parse_statistics(text: &str) -> Option<[f32; OUTPUTS]> {
    let values: Vec<f32> = text.split(',').map(|v| v.trim().parse().ok()).collect::<Option<_>>()?;
    values.try_into().ok()
}

/// The user's controls of the contact function (spec §1.9): `alpha` scales the step frequency
/// (1.25 gives a quarter more steps), `beta` raises the contact threshold (0.1–0.2 gives shorter
/// steps; near 0.5 skips steps).
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct Stepping {
    pub alpha: f64,
    pub beta: f64,
}

impl Default for Stepping {
    fn default() -> Self {
        Stepping { alpha: 1.0, beta: 0.0 }
    }
}

/// F(ω, τ): contacts ±1 `(4, frames)` from a gait `(5, frames)`. Foot j is down at frame t when
/// `sin(Σ_{s≤t} α ω_s + a_j) > clip(cos τ_j(t) + β, −0.5, 0.9)`. The phase is summed in f64: in f32
/// it drifts by about 7e-4 rad over 7200 frames and flips contacts near their threshold.
pub fn contacts(gait: &[f32], stepping: Stepping) -> Vec<f32> {
    let frames = gait.len() / OUTPUTS;
    let mut out = vec![0.0f32; 4 * frames];
    let mut phase = 0.0f64;
    for t in 0..frames {
        phase += stepping.alpha * f64::from(gait[t]);
        for (j, offset) in OFFSETS.iter().enumerate() {
            let tau = f64::from(gait[(1 + j) * frames + t]);
            let threshold = (tau.cos() + stepping.beta).clamp(-0.5, 0.9);
            out[j * frames + t] = if (phase + offset).sin() > threshold { 1.0 } else { -1.0 };
        }
    }
    out
}

/// Γ's training targets for one window's contacts `(4, frames)` in {0, 1} (spec §1.8), as
/// `(5, frames)`: ω and the four τ.
///
/// - ω: at each contact change at frame k, with the previous change at `last`, a phase of length
///   k − last + 1 strictly between 10 and 60 frames sets ω over it to π / (k − last); other phases
///   carry the previous value on. Frames left at 0 take the mean of the set ones, and ω is the mean
///   over the four channels. A window with no usable phase at all takes `fallback`.
/// - τ_j: π r / (1 + r), with r the ratio of down to up frames within ±100 frames (r = ∞ → 100).
pub fn labels(contacts: &[f32], fallback: f32) -> Vec<f32> {
    let frames = contacts.len() / 4;
    let mut out = vec![0.0f32; OUTPUTS * frames];
    let down = |j: usize, t: usize| contacts[j * frames + t] > 0.5;
    let mut omega = vec![0.0f64; frames];
    let mut channels_set = 0;
    for j in 0..4 {
        let mut w = vec![0.0f64; frames];
        let (mut last, mut previous) = (0usize, 0.0f64);
        for k in 1..frames {
            if down(j, k) == down(j, k - 1) {
                continue;
            }
            let length = k - last + 1;
            let value = if length > 10 && length < 60 { PI / (k - last) as f64 } else { previous };
            w[last..=k].iter_mut().for_each(|v| *v = value);
            previous = value;
            last = k;
        }
        let set: Vec<f64> = w.iter().copied().filter(|&v| v != 0.0).collect();
        if set.is_empty() {
            continue;
        }
        channels_set += 1;
        let mean = set.iter().sum::<f64>() / set.len() as f64;
        for (o, v) in omega.iter_mut().zip(&w) {
            *o += if *v == 0.0 { mean } else { *v };
        }
    }
    for t in 0..frames {
        out[t] = if channels_set == 0 { fallback } else { (omega[t] / channels_set as f64) as f32 };
    }
    for j in 0..4 {
        let mut prefix = vec![0usize; frames + 1];
        for t in 0..frames {
            prefix[t + 1] = prefix[t] + usize::from(down(j, t));
        }
        for t in 0..frames {
            let (lo, hi) = (t.saturating_sub(100), (t + 101).min(frames));
            let (on, total) = (prefix[hi] - prefix[lo], hi - lo);
            let off = total - on;
            let r = if off == 0 { 100.0 } else { on as f64 / off as f64 };
            out[(1 + j) * frames + t] = (PI * r / (1.0 + r)) as f32;
        }
    }
    out
}

impl Network for Footstepper {
    type Config = ();
    const ARCHS: &'static [&'static str] = &["footstepper"];
    const WHAT: &'static str = "a foot-contact network";
    const TRAINED_BY: &'static str = "train footstepper";

    fn fresh(gpu: &Gpu, (): (), seed: Seed) -> std::result::Result<Self, crate::Error> {
        Ok(Footstepper::new(gpu, seed)?)
    }

    /// The weights, and the output statistics from [`MEAN_KEY`] and [`STD_KEY`].
    fn restore(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> std::result::Result<Self, crate::Error> {
        let mut f = Footstepper::new(gpu, Seed(0))?;
        network::load_parameters(gpu, &f.store, checkpoint, path)?;
        let stats = |key: &str| {
            let text = checkpoint.meta.get(key).map_or("", String::as_str);
            parse_statistics(text).ok_or_else(|| CheckpointError {
                path: path.into(),
                problem: format!("`{key}` is `{text}`, not {OUTPUTS} numbers"),
            })
        };
        f.output_mean = stats(MEAN_KEY)?;
        f.output_std = stats(STD_KEY)?;
        Ok(f)
    }

    fn arch(&self) -> &'static str {
        Self::ARCHS[0]
    }

    fn title(&self) -> String {
        "foot-contact network Γ: gait MSE (normalised)".into()
    }

    fn layers(&self) -> Vec<Layer> {
        self.layers.clone()
    }

    fn store(&self) -> &ParamStore {
        &self.store
    }

    fn objective(&self, _shape: Shape) -> Objective {
        Footstepper::objective(self)
    }

    fn inputs(&self) -> std::ops::Range<usize> {
        INPUTS
    }

    /// The gait labels of each window's contacts (spec §1.8), normalised by the training labels'
    /// statistics, which a fresh network takes on here.
    fn targets(&mut self, data: &Dataset, resumed: bool) -> Targets {
        let frames = data.window;
        let (mut train, mut validation) = (Vec::new(), Vec::new());
        for n in 0..data.len() {
            let w = data.window(n);
            let contacts = &w[layout::CONTACTS.start * frames..layout::CONTACTS.end * frames];
            if data.window_split[n] == 0 { &mut train } else { &mut validation }
                .extend(labels(contacts, FALLBACK_STEP));
        }
        if !resumed {
            (self.output_mean, self.output_std) = label_statistics(&train, frames);
        }
        let normalise = |labels: &mut [f32]| {
            for (i, v) in labels.iter_mut().enumerate() {
                let c = (i / frames) % OUTPUTS;
                *v = (*v - self.output_mean[c]) / self.output_std[c];
            }
        };
        normalise(&mut train);
        normalise(&mut validation);
        Targets::Own { channels: OUTPUTS, train, validation }
    }

    fn metadata(&self) -> Vec<(String, String)> {
        vec![
            (MEAN_KEY.into(), format_statistics(&self.output_mean)),
            (STD_KEY.into(), format_statistics(&self.output_std)),
        ]
    }
}

/// Γ's target statistics: the mean and the std over time and windows, per output. The original
/// averaged per-clip stds over time instead (spec §1.8); over 240-frame windows, whose τ barely
/// moves within ±100 frames, that std is tiny and blows the targets up, so the std here is pooled.
/// A constant label gets std 1.
fn label_statistics(labels: &[f32], frames: usize) -> ([f32; OUTPUTS], [f32; OUTPUTS]) {
    let (mut mean, mut std) = ([0.0f32; OUTPUTS], [0.0f32; OUTPUTS]);
    for c in 0..OUTPUTS {
        let values = || labels.chunks(frames).skip(c).step_by(OUTPUTS).flatten().map(|&v| f64::from(v));
        let n = values().count().max(1) as f64;
        let m = values().sum::<f64>() / n;
        let s = (values().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt() as f32;
        mean[c] = m as f32;
        std[c] = if s > 1e-6 { s } else { 1.0 };
    }
    (mean, std)
}
