//! Blending two clips, and a transition from one into the other, in hidden space (Holden et al.
//! 2015's claim that interpolation along the manifold avoids blending artefacts): the hidden units
//! mixed, decoded, then the constraint pass; beside it the naive answer, the features mixed.
//!
//! A [`Plan`] says, for every output frame, which frame of A and of B it takes and B's weight. A mix
//! takes both from frame 0 with one weight over the shorter clip's length; a transition plays A,
//! starts B at frame `at`, and moves B's weight from 0 to 1 over `over` frames with a smoothstep.

use manifold_core::Gpu;
use manifold_model::manifold::Manifold;
use manifold_motion::layout::{self, CHANNELS};

use crate::cost::{self, Cost, Term};
use crate::decoder::Folded;
use crate::error::{Error, Result};
use crate::graph::{EDIT_ADAM, EditGraph, Statistics};

/// Which frames of A and B each output frame mixes, and with what weight of B.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// B's first frame in the output (0 for a mix; even, so it falls on a hidden frame).
    pub offset: usize,
    /// B's weight per output frame.
    pub weights: Vec<f32>,
    pub frames_a: usize,
    pub frames_b: usize,
}

fn fail(problem: String) -> Error {
    Error::Input { what: "blend".into(), problem }
}

impl Plan {
    /// `(1 − t)·A + t·B` over the shorter clip's frames.
    pub fn mix(frames_a: usize, frames_b: usize, t: f32) -> Result<Plan> {
        if !(0.0..=1.0).contains(&t) {
            return Err(fail(format!("--t {t} must be in [0, 1]")));
        }
        let frames = frames_a.min(frames_b);
        Ok(Plan { offset: 0, weights: vec![t; frames], frames_a, frames_b })
    }

    /// A until frame `at`, then B from its first frame, B's weight rising over `over` frames.
    pub fn transition(frames_a: usize, frames_b: usize, at: usize, over: usize) -> Result<Plan> {
        let at = at & !1;
        if over == 0 || at + over > frames_a || over > frames_b {
            return Err(fail(format!(
                "a transition at frame {at} over {over} frames needs A to reach frame {} (it has {frames_a}) and B \
                 to have {over} frames (it has {frames_b})",
                at + over
            )));
        }
        let weights = (0..at + frames_b)
            .map(|t| match t {
                t if t < at => 0.0,
                t if t >= at + over => 1.0,
                t => {
                    let x = (t - at) as f32 / over as f32;
                    x * x * (3.0 - 2.0 * x)
                }
            })
            .collect();
        Ok(Plan { offset: at, weights, frames_a, frames_b })
    }

    pub fn frames(&self) -> usize {
        self.weights.len()
    }

    /// The frames of A and B that output frame `t` takes (each clamped into its clip).
    pub fn sources(&self, t: usize) -> (usize, usize) {
        (t.min(self.frames_a - 1), t.saturating_sub(self.offset).min(self.frames_b - 1))
    }

    /// How many output frames at the start are A's alone, before B has any weight: up to a
    /// transition, all of a mix at t = 0, none of any other mix.
    pub fn a_alone(&self) -> usize {
        self.weights.iter().position(|&w| w > 0.0).unwrap_or(self.frames())
    }

    /// The frames where both clips contribute: the transition, or the whole of a mix.
    pub fn mixed(&self) -> std::ops::Range<usize> {
        let first = self.weights.iter().position(|&w| w > 0.0).unwrap_or(0);
        let last = self.weights.iter().rposition(|&w| w < 1.0).map_or(self.frames(), |l| l + 1);
        first.min(last)..last
    }
}

/// The features mixed frame by frame, frame-major `(frames, CHANNELS)`: the naive blend.
pub fn naive(a: &[f32], b: &[f32], plan: &Plan) -> Vec<f32> {
    (0..plan.frames())
        .flat_map(|t| {
            let ((ia, ib), w) = (plan.sources(t), plan.weights[t]);
            (0..CHANNELS).map(move |c| a[ia * CHANNELS + c] * (1.0 - w) + b[ib * CHANNELS + c] * w)
        })
        .collect()
}

/// Hidden units `(hidden, frames / 2)` of both clips mixed by `plan`, hidden frame k taking output
/// frames 2k and 2k + 1's mean weight.
fn mix_hidden(ha: &[f32], hb: &[f32], hidden: usize, plan: &Plan, half: usize) -> Vec<f32> {
    let (na, nb) = (ha.len() / hidden, hb.len() / hidden);
    let mut out = vec![0.0f32; hidden * half];
    for k in 0..half {
        let (t0, t1) = ((2 * k).min(plan.frames() - 1), (2 * k + 1).min(plan.frames() - 1));
        let w = 0.5 * (plan.weights[t0] + plan.weights[t1]);
        let (ka, kb) = (k.min(na - 1), k.saturating_sub(plan.offset / 2).min(nb - 1));
        for c in 0..hidden {
            out[c * half + k] = ha[c * na + ka] * (1.0 - w) + hb[c * nb + kb] * w;
        }
    }
    out
}

/// The hidden-space blend: decode of the mixed hidden units, then `iterations` of foot sliding,
/// bone lengths and the trajectory, all three from the naive blend's contacts, root motion and
/// (weighted) bone lengths; the result carries the naive blend's root motion and contacts (thresholded).
pub fn hidden(
    gpu: &Gpu,
    manifold: &Manifold,
    decoder: &Folded,
    a: &[f32],
    b: &[f32],
    plan: &Plan,
    iterations: usize,
) -> Result<Vec<f32>> {
    let frames = plan.frames();
    let mix = naive(a, b, plan);
    let hidden = manifold.model.config.hidden;
    let (ha, _) = manifold.encode(gpu, a)?;
    let (hb, _) = manifold.encode(gpu, b)?;
    let padded = frames.next_multiple_of(manifold.model.config.frame_multiple());
    let h0 = mix_hidden(&ha, &hb, hidden, plan, padded / 2);
    let mean_w = plan.weights.iter().sum::<f32>() / frames.max(1) as f32;
    let (la, lb) = (cost::measured_lengths(a), cost::measured_lengths(b));
    let lengths: Vec<f32> = la.iter().zip(&lb).map(|(x, y)| x * (1.0 - mean_w) + y * mean_w).collect();
    let terms = vec![
        Term::FootSliding { contacts: cost::channels(&mix, layout::CONTACTS, padded) },
        Term::BoneLengths { lengths },
        Term::Trajectory { target: cost::channels(&mix, layout::ROOT_MOTION, padded) },
    ];
    let (mean, std) = (&manifold.checkpoint.mean, &manifold.checkpoint.std);
    let cost = Cost::of(terms, manifold.quirks());
    let mut graph = EditGraph::new(gpu, decoder, Statistics { mean, std }, &h0, padded, &cost, EDIT_ADAM)?;
    graph.run(gpu, iterations, 0)?;
    let mut out = graph.motion(gpu)?;
    out.truncate(frames * CHANNELS);
    for t in 0..frames {
        let frame = &mut out[t * CHANNELS..(t + 1) * CHANNELS];
        frame[layout::REFERENCE].fill(0.0);
        frame[layout::ROOT_MOTION].copy_from_slice(&mix[t * CHANNELS..][layout::ROOT_MOTION]);
        for c in layout::CONTACTS {
            frame[c] = if mix[t * CHANNELS + c] > 0.5 { 1.0 } else { 0.0 };
        }
    }
    Ok(out)
}

/// Mean jerk, |Δ³p| per frame³ in feature units, of the world positions of every joint over the
/// frames `range` (clamped to the clip): how abruptly a motion changes.
pub fn jerk(world: &[glam::Vec3], joints: usize, range: std::ops::Range<usize>) -> f64 {
    let frames = world.len() / joints.max(1);
    let (start, end) = (range.start.min(frames), range.end.min(frames));
    let (mut sum, mut n) = (0.0f64, 0usize);
    for t in start..end.saturating_sub(3).max(start) {
        for j in 1..joints {
            let p = |k: usize| world[(t + k) * joints + j];
            sum += f64::from((p(3) - 3.0 * p(2) + 3.0 * p(1) - p(0)).length());
            n += 1;
        }
    }
    sum / n.max(1) as f64
}
