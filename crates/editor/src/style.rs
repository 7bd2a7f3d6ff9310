//! Style transfer in hidden space (Holden, Saito, Komura 2016 §7.3; spec §1.11), and the nearest
//! centroid classifier that says which style a motion has.
//!
//! Two passes, each an [`EditGraph`] run:
//! 1. H moves towards the style clip's Gram matrix of hidden units, `s · mean((G(H) − G_s)²)`, while
//!    staying near the content's hidden units, `c · mean((H − H_c)²)`, with `s = w / (1 + w)` and
//!    `c = 1 / (1 + w)` for a style weight w (the original's 0.1 gives its 0.1/1.1 and 1/1.1); a
//!    per-frame Gram's term is scaled by [`REFERENCE_HIDDEN_FRAMES`]².
//! 2. The content's root velocity is rescaled to the transfer's own speed, its turning and contacts
//!    are kept, and foot sliding, bone lengths and that trajectory are enforced; the result carries
//!    the rescaled trajectory and the content's contacts in its last seven channels.
//!
//! The Gram is divided by the hidden frames by default, so clips of different lengths compare; the
//! original's sum (`GramScale::Sum`) keeps its 2× mismatch between a 480-frame content and a
//! 240-frame style (spec §0, quirk 6).

use std::time::Instant;

use manifold_core::ops::gram::GramScale;
use manifold_core::{Gpu, Seed, reference};
use manifold_model::manifold::Manifold;
use manifold_motion::features::Quirks;
use manifold_motion::layout::{self, CHANNELS};

use crate::cost::{self, Cost, Term};
use crate::decoder::Folded;
use crate::encoder::Encoder;
use crate::error::{Error, Result};
use crate::graph::{EDIT_ADAM, EditGraph, Statistics};

/// The hidden frames of the original's style clip (240 frames, pooled once). A per-frame Gram is the
/// original's divided by this for such a clip, so the style term is scaled back by its square: at
/// the same weight the two conventions pull alike on a 240-frame style clip, and the per-frame one
/// also on clips of other lengths.
pub const REFERENCE_HIDDEN_FRAMES: f32 = 120.0;

/// Where the first pass starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Init {
    /// The content's own hidden units.
    Content,
    /// The original's start: uniform noise in feature space, `U(±sqrt(6 / (73 + frames)))·std + mean`,
    /// encoded; deterministic in the seed.
    Noise(u64),
}

/// What the first pass's style term measures the Gram of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GramOf {
    /// The hidden units it moves, as the original does: `G(H)`.
    Hidden,
    /// The motion it writes, encoded again: `G(Φ(V(H)))`. The decoder and the encoder are not
    /// inverses, so a style reached in H is largely lost once the motion is decoded and encoded
    /// again; measured through the encoder, the style is the written motion's own.
    Motion,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// w: the style term weighs w / (1 + w), the content term 1 / (1 + w).
    pub style_weight: f32,
    pub iterations: usize,
    /// The second pass's iterations (the original's 100).
    pub constraint_iterations: usize,
    pub init: Init,
    pub scale: GramScale,
    pub gram_of: GramOf,
    /// The second pass keeps the first pass's style term beside the constraints. Without it, the
    /// constraints' 100 Adam steps (each moving every hidden unit by about the learning rate, however
    /// small its gradient) walk the motion off the style it reached: measured on Bandai-Namco, the
    /// written motion's Gram distance to the style grows some 50×.
    pub hold_style: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            style_weight: 0.1,
            iterations: 250,
            constraint_iterations: 100,
            init: Init::Content,
            scale: GramScale::PerFrame,
            gram_of: GramOf::Motion,
            hold_style: true,
        }
    }
}

/// A transfer and what it measured. Distances are in normalised hidden units: the Gram distance is
/// `mean((G − G_style)²)` with per-frame Grams, the content distance `mean((H − H_content)²)`.
#[derive(Clone, Debug)]
pub struct Transfer {
    /// The result, frame-major `(frames, CHANNELS)` in feature units, the content's length.
    pub motion: Vec<f32>,
    /// After the first pass, before the constraints.
    pub styled: Vec<f32>,
    /// Gram distance to the style of the result's encoding, and of the content's.
    pub gram_distance: f64,
    /// The same of the first pass's motion, before the constraints.
    pub styled_gram_distance: f64,
    /// Gram distance to the style of the hidden units the first pass left (before decoding; with
    /// [`GramOf::Motion`] not what it optimised).
    pub optimised_gram_distance: f64,
    pub content_gram_distance: f64,
    /// Content distance of the result's encoding, and of the style clip's (over the frames the two
    /// clips share).
    pub content_distance: f64,
    pub style_content_distance: f64,
    /// Mean ground speed of the first pass's result over the content's.
    pub speed_ratio: f64,
    pub seconds: [f64; 2],
}

/// The Gram matrix `(hidden, hidden)` of hidden units `(hidden, frames)`.
pub fn gram(h: &[f32], hidden: usize, scale: GramScale) -> Vec<f32> {
    reference::gram::forward(scale, 1, hidden, h.len() / hidden.max(1), h)
}

/// `mean((a − b)²)`.
pub fn distance(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>() / n as f64
}

/// The mean of `(hidden, frames)` hidden units' first `frames` frames against another's, over the
/// frames both have.
fn shared_distance(a: &[f32], b: &[f32], hidden: usize) -> f64 {
    let (fa, fb) = (a.len() / hidden, b.len() / hidden);
    let n = fa.min(fb);
    let sum: f64 =
        (0..hidden).map(|c| (0..n).map(|t| f64::from(a[c * fa + t] - b[c * fb + t]).powi(2)).sum::<f64>()).sum();
    sum / (hidden * n).max(1) as f64
}

/// Mean ground speed (root velocity) of features `(frames, CHANNELS)`.
pub fn mean_speed(features: &[f32]) -> f64 {
    let frames = features.len() / CHANNELS;
    let v = layout::ROOT_VELOCITY.start;
    let sum: f64 = (0..frames)
        .map(|t| f64::from(features[t * CHANNELS + v]).hypot(f64::from(features[t * CHANNELS + v + 1])))
        .sum();
    sum / frames.max(1) as f64
}

/// Transfers `style`'s style onto `content` (both frame-major `(frames, CHANNELS)` features of the
/// manifold's conventions).
pub fn transfer(
    gpu: &Gpu,
    manifold: &Manifold,
    decoder: &Folded,
    content: &[f32],
    style: &[f32],
    options: Options,
) -> Result<Transfer> {
    let w = options.style_weight;
    if !(w.is_finite() && w >= 0.0) {
        return Err(Error::Input { what: "style weight".into(), problem: format!("{w} is not a number ≥ 0") });
    }
    if content.len() < CHANNELS || style.len() < CHANNELS {
        return Err(Error::Input {
            what: "clips".into(),
            problem: "the content and the style need a frame each".into(),
        });
    }
    let hidden = manifold.model.config.hidden;
    let (h_content, padded) = manifold.encode(gpu, content)?;
    let (h_style, _) = manifold.encode(gpu, style)?;
    let pass = Passes { gpu, manifold, decoder, options, padded };

    let clock = Instant::now();
    let style_term = pass.style_term(gram(&h_style, hidden, options.scale))?;
    let (h1, styled) = pass.style(content, &h_content, &style_term)?;
    let first = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let (motion, speed_ratio) = pass.constraints(content, &styled, &h1, style_term)?;
    let second = clock.elapsed().as_secs_f64();

    let per_frame = |h: &[f32]| gram(h, hidden, GramScale::PerFrame);
    let style_per_frame = per_frame(&h_style);
    let (h_result, _) = manifold.encode(gpu, &motion)?;
    let (h_styled, _) = manifold.encode(gpu, &styled)?;
    Ok(Transfer {
        styled_gram_distance: distance(&per_frame(&h_styled), &style_per_frame),
        gram_distance: distance(&per_frame(&h_result), &style_per_frame),
        optimised_gram_distance: distance(&per_frame(&h1), &style_per_frame),
        content_gram_distance: distance(&per_frame(&h_content), &style_per_frame),
        content_distance: distance(&h_result, &h_content),
        style_content_distance: shared_distance(&h_style, &h_content, hidden),
        speed_ratio,
        seconds: [first, second],
        motion,
        styled,
    })
}

/// The two passes of a transfer, on one model and padding.
struct Passes<'a> {
    gpu: &'a Gpu,
    manifold: &'a Manifold,
    decoder: &'a Folded,
    options: Options,
    /// Frames of the hidden units' input, the content's padded.
    padded: usize,
}

impl Passes<'_> {
    fn statistics(&self) -> Statistics<'_> {
        Statistics { mean: &self.manifold.checkpoint.mean, std: &self.manifold.checkpoint.std }
    }

    /// The style term towards `target`, a Gram of the style clip's hidden units, and its weight.
    fn style_term(&self, target: Vec<f32>) -> Result<(f32, Term)> {
        let (w, scale) = (self.options.style_weight, self.options.scale);
        let rescale = match scale {
            GramScale::PerFrame => REFERENCE_HIDDEN_FRAMES * REFERENCE_HIDDEN_FRAMES,
            GramScale::Sum => 1.0,
        };
        let term = match self.options.gram_of {
            GramOf::Hidden => Term::Style { gram: target, scale },
            GramOf::Motion => {
                Term::DecodedStyle { gram: target, scale, encoder: Encoder::of(self.gpu, &self.manifold.model)? }
            }
        };
        Ok((w / (1.0 + w) * rescale, term))
    }

    /// Where the first pass starts: the content's hidden units, or encoded noise.
    fn start(&self, frames: usize, h_content: &[f32]) -> Result<Vec<f32>> {
        let Init::Noise(seed) = self.options.init else { return Ok(h_content.to_vec()) };
        let (mean, std) = (&self.manifold.checkpoint.mean, &self.manifold.checkpoint.std);
        let limit = (6.0 / (CHANNELS + frames) as f32).sqrt();
        let noise: Vec<f32> = (0..frames * CHANNELS)
            .map(|i| {
                let u = manifold_core::rng::uniform(i as u32, Seed(seed)) * 2.0 - 1.0;
                u * limit * std[i % CHANNELS] + mean[i % CHANNELS]
            })
            .collect();
        Ok(self.manifold.encode(self.gpu, &noise)?.0)
    }

    /// Pass 1, style and content: the hidden units it leaves, and their motion.
    fn style(&self, content: &[f32], h_content: &[f32], (weight, term): &(f32, Term)) -> Result<(Vec<f32>, Vec<f32>)> {
        let frames = content.len() / CHANNELS;
        let h0 = self.start(frames, h_content)?;
        let w = self.options.style_weight;
        let terms = vec![(*weight, term.clone()), (1.0 / (1.0 + w), Term::Content { hidden: h_content.to_vec() })];
        let cost = Cost { terms };
        let mut graph = EditGraph::new(self.gpu, self.decoder, self.statistics(), &h0, self.padded, &cost, EDIT_ADAM)?;
        graph.run(self.gpu, self.options.iterations, 0)?;
        let mut styled = graph.motion(self.gpu)?;
        styled.truncate(frames * CHANNELS);
        Ok((graph.hidden(self.gpu)?, styled))
    }

    /// Pass 2: the content's trajectory at the transfer's speed, its contacts, the constraints (and
    /// the style term, held). The motion, its root motion and contacts the content's rescaled, and
    /// that speed over the content's.
    fn constraints(
        &self,
        content: &[f32],
        styled: &[f32],
        h1: &[f32],
        (weight, term): (f32, Term),
    ) -> Result<(Vec<f32>, f64)> {
        let frames = content.len() / CHANNELS;
        let content_speed = mean_speed(content);
        let speed_ratio = if content_speed > 1e-6 { mean_speed(styled) / content_speed } else { 1.0 };
        let mut tail = content.to_vec();
        for t in 0..frames {
            for c in layout::ROOT_VELOCITY {
                tail[t * CHANNELS + c] = (f64::from(content[t * CHANNELS + c]) * speed_ratio) as f32;
            }
        }
        let terms = vec![
            Term::FootSliding { contacts: cost::channels(&tail, layout::CONTACTS, self.padded) },
            Term::BoneLengths { lengths: cost::measured_lengths(content) },
            Term::Trajectory { target: cost::channels(&tail, layout::ROOT_MOTION, self.padded) },
        ];
        let quirks = if self.options.scale == GramScale::Sum { Quirks::Original } else { Quirks::Corrected };
        let mut cost = Cost::of(terms, quirks);
        if self.options.hold_style {
            cost.terms.push((weight, term));
        }
        let mut graph = EditGraph::new(self.gpu, self.decoder, self.statistics(), h1, self.padded, &cost, EDIT_ADAM)?;
        graph.run(self.gpu, self.options.constraint_iterations, 0)?;
        let mut motion = graph.motion(self.gpu)?;
        motion.truncate(frames * CHANNELS);
        for t in 0..frames {
            motion[t * CHANNELS..][layout::REFERENCE].fill(0.0);
            for c in layout::ROOT_MOTION.start..layout::CONTACTS.end {
                motion[t * CHANNELS + c] = tail[t * CHANNELS + c];
            }
        }
        Ok((motion, speed_ratio))
    }
}

/// Nearest style centroid in Gram space: each style's mean per-frame Gram.
#[derive(Clone, Debug, Default)]
pub struct Centroids {
    pub labels: Vec<String>,
    pub grams: Vec<Vec<f32>>,
}

impl Centroids {
    /// The centroids of labelled per-frame Grams.
    pub fn fit<'a>(examples: impl IntoIterator<Item = (&'a str, &'a [f32])>) -> Centroids {
        let mut out = Centroids::default();
        let mut counts: Vec<usize> = Vec::new();
        for (label, g) in examples {
            let k = match out.labels.iter().position(|l| l == label) {
                Some(k) => k,
                None => {
                    out.labels.push(label.to_string());
                    out.grams.push(vec![0.0; g.len()]);
                    counts.push(0);
                    out.labels.len() - 1
                }
            };
            out.grams[k].iter_mut().zip(g).for_each(|(sum, v)| *sum += v);
            counts[k] += 1;
        }
        for (g, n) in out.grams.iter_mut().zip(counts) {
            g.iter_mut().for_each(|v| *v /= n as f32);
        }
        out
    }

    /// The nearest centroid's label and each centroid's distance, in `labels` order.
    pub fn classify(&self, gram: &[f32]) -> (&str, Vec<f64>) {
        let distances: Vec<f64> = self.grams.iter().map(|g| distance(g, gram)).collect();
        let best = (0..distances.len()).min_by(|&a, &b| distances[a].total_cmp(&distances[b])).unwrap_or(0);
        (self.labels.get(best).map_or("", String::as_str), distances)
    }
}
