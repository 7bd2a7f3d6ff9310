//! Synthesis from a trajectory (Holden 2016 §5–7; spec §1.9, steps 2–6): Γ and F(ω, τ) give the
//! foot contacts, Υ and the CAE's decoder the motion, and the editor removes foot sliding, keeps the
//! bone lengths and follows the trajectory.

use std::time::Instant;

use manifold_core::{Gpu, Shape, Tensor};
use manifold_model::footstepper::{self, Stepping};
use manifold_model::{Footstepper, Regressor};
use manifold_motion::features::Quirks;
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::path;
use manifold_motion::retarget::Proportions;

use crate::cost::{self, Cost, Term};
use crate::decoder::Decoder;
use crate::error::Result;
use crate::graph::{EDIT_ADAM, EditGraph, Statistics};

/// The three networks synthesis runs, and what their checkpoints say about the data.
pub struct Models {
    /// Υ, with the CAE whose decoder it drives.
    pub regressor: Regressor,
    pub stepper: Footstepper,
    /// The CAE's normalisation, which Υ's inputs use too.
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// Γ's own normalisation of its root-motion inputs (the released Γ's is the released CAE's).
    pub stepper_mean: Vec<f32>,
    pub stepper_std: Vec<f32>,
    pub cm: f64,
    pub quirks: Quirks,
    /// The body the networks were trained in, which results leave by IK.
    pub proportions: Proportions,
    /// The training data's speeds (5th–95th percentile), m/s.
    pub speed_range: Option<(f64, f64)>,
    /// The training captures' skating ratio, when the checkpoint records it.
    pub captures_skating_ratio: Option<f64>,
}

/// Seconds per stage, as the paper reports them.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stages {
    pub footsteps: f64,
    pub synthesis: f64,
    pub constraints: f64,
}

/// Synthesised features before and after editing (`(frames, CHANNELS)`, the last seven channels
/// the input's), the cost terms, and the stages' seconds.
pub struct Synthesised {
    pub before: Vec<f32>,
    pub after: Vec<f32>,
    pub names: Vec<&'static str>,
    pub terms_before: Vec<f32>,
    pub terms_after: Vec<f32>,
    pub stages: Stages,
}

/// Normalised channel-major `(CHANNELS, frames)` to feature units, frame-major.
fn frame_major(y: &[f32], mean: &[f32], std: &[f32], frames: usize) -> Vec<f32> {
    (0..frames * CHANNELS)
        .map(|i| y[(i % CHANNELS) * frames + i / CHANNELS] * std[i % CHANNELS] + mean[i % CHANNELS])
        .collect()
}

/// Steps 2–6 of spec §1.9 along a trajectory.
pub fn synthesise(
    gpu: &Gpu,
    models: &Models,
    trajectory: &path::Trajectory,
    stepping: Stepping,
    iterations: usize,
) -> Result<Synthesised> {
    let (mean, std) = (&models.mean, &models.std);
    let padded = trajectory.frames.next_multiple_of(models.regressor.cae.config.frame_multiple());
    let root = PaddedRoot { trajectory, padded };
    // Footsteps: Γ on the normalised trajectory, then F(ω, τ).
    let clock = Instant::now();
    let gait = models.stepper.gait(gpu, &root.normalised(&models.stepper_mean, &models.stepper_std))?;
    let signs = footstepper::contacts(&gait, stepping);
    let footsteps = clock.elapsed().as_secs_f64();
    // Υ, then the decoder.
    let clock = Instant::now();
    let (hidden, lengths) = regress(gpu, models, &root, &signs)?;
    let folded = Decoder::of(gpu, &models.regressor.cae)?.fold();
    let contacts: Vec<f32> = signs.iter().map(|&s| if s > 0.0 { 1.0 } else { 0.0 }).collect();
    let terms = vec![
        Term::FootSliding { contacts: contacts.clone() },
        Term::BoneLengths { lengths },
        Term::Trajectory { target: root.values() },
    ];
    let cost = Cost::of(terms, models.quirks);
    let mut graph = EditGraph::new(gpu, &folded, Statistics { mean, std }, &hidden, padded, &cost, EDIT_ADAM)?;
    let first = graph.motion(gpu)?;
    let synthesis = clock.elapsed().as_secs_f64();
    // Editing.
    let clock = Instant::now();
    let terms_before = graph.cost(gpu)?;
    graph.run(gpu, iterations, 0)?;
    let terms_after = graph.cost(gpu)?;
    let edited = graph.motion(gpu)?;
    let constraints = clock.elapsed().as_secs_f64();
    Ok(Synthesised {
        before: root.with_inputs(first, &contacts),
        after: root.with_inputs(edited, &contacts),
        names: graph.term_names().to_vec(),
        terms_before,
        terms_after,
        stages: Stages { footsteps, synthesis, constraints },
    })
}

/// Υ's hidden units for the trajectory and contact signs `signs`, `(1, hidden, padded / 2)`, and
/// the bone lengths of the body the manifold makes: each bone's mean in the decoder's own output.
fn regress(gpu: &Gpu, models: &Models, root: &PaddedRoot<'_>, signs: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
    let (mean, std, padded) = (&models.mean, &models.std, root.padded);
    let mut x = root.normalised(mean, std);
    x.extend(signs);
    let input = Tensor::from_slice(gpu, Shape::new(1, 7, padded), &x)?;
    let hidden = models.regressor.hidden(gpu, &input)?;
    let decoded = models.regressor.cae.decode(gpu, &hidden)?.download(gpu)?;
    let lengths = cost::measured_lengths(&frame_major(&decoded, mean, std, padded));
    Ok((hidden.download(gpu)?, lengths))
}

/// A trajectory's root motion over `padded` frames, the last frame held past its end.
struct PaddedRoot<'a> {
    trajectory: &'a path::Trajectory,
    padded: usize,
}

impl PaddedRoot<'_> {
    /// The root motion at padded frame `t`, channel `k` of three.
    fn at(&self, k: usize, t: usize) -> f32 {
        let frames = self.trajectory.frames;
        self.trajectory.root[k * frames + t.min(frames - 1)]
    }

    /// `(3, padded)` as they are.
    fn values(&self) -> Vec<f32> {
        (0..3).flat_map(|k| (0..self.padded).map(move |t| self.at(k, t))).collect()
    }

    /// `(3, padded)` normalised by the root-motion channels of `mean` and `std`.
    fn normalised(&self, mean: &[f32], std: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0f32; 3 * self.padded];
        for (k, c) in layout::ROOT_MOTION.enumerate() {
            for t in 0..self.padded {
                out[k * self.padded + t] = (self.at(k, t) - mean[c]) / std[c];
            }
        }
        out
    }

    /// `data` cut to the trajectory's frames, its last seven channels the input's, as the original
    /// writes them (the root motion and `contacts`, `(4, padded)`), and the reference joint zero by
    /// definition.
    fn with_inputs(&self, mut data: Vec<f32>, contacts: &[f32]) -> Vec<f32> {
        let (frames, padded) = (self.trajectory.frames, self.padded);
        data.truncate(frames * CHANNELS);
        for t in 0..frames {
            data[t * CHANNELS..][layout::REFERENCE].fill(0.0);
            for (k, c) in layout::ROOT_MOTION.enumerate() {
                data[t * CHANNELS + c] = self.trajectory.root[k * frames + t];
            }
            for (k, c) in layout::CONTACTS.enumerate() {
                data[t * CHANNELS + c] = contacts[k * padded + t];
            }
        }
        data
    }
}
