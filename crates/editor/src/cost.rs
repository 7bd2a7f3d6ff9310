//! What an edit minimises: a list of weighted terms over the decoded motion V (feature units,
//! `(channels, frames)`) and the hidden units H (spec §1.10, §1.11).

use manifold_core::ops::bone_length::Bone;
use manifold_core::ops::foot_sliding::Feet;
use manifold_core::ops::gram::GramScale;
use manifold_core::ops::pin::Pin;
use manifold_core::ops::root_path::Root;
use manifold_motion::canonical::{self, JOINTS};
use manifold_motion::features::Quirks;
use manifold_motion::layout;

use crate::encoder::Encoder;

/// One cost term.
#[derive(Clone, Debug, PartialEq)]
pub enum Term {
    /// The feet held still on their contact frames, and above the floor (§1.10). `contacts`
    /// `(4, frames)`, on where > 0.5, in [`layout::CONTACTS`] order.
    FootSliding { contacts: Vec<f32> },
    /// Every bone of the canonical skeleton at its length; `lengths[j]` is joint j's bone (to its
    /// parent), for j in 2..JOINTS (0 and 1 are ignored: the reference-to-hips link is no bone).
    BoneLengths { lengths: Vec<f32> },
    /// Root velocity and yaw velocity against a target `(3, frames)`: `10 · mean(Δ²)` (§1.10).
    Trajectory { target: Vec<f32> },
    /// Joints held at positions (see [`manifold_core::ops::pin`]); each pin carries its own weight.
    Pins(Vec<Pin>),
    /// The hidden units against given ones, `mean((H − H_c)²)` (§1.11).
    Content { hidden: Vec<f32> },
    /// The values a fix keeps: `10 · Σ w (V − target)² / Σ w` over every channel, `target` and
    /// `weights` `(CHANNELS, frames)`; a weight of 0 marks a value the capture lost.
    Known { target: Vec<f32>, weights: Vec<f32> },
    /// The hidden units' Gram matrix against a style's, `mean((G(H) − G_s)²)` (§1.11); `gram` is
    /// `(hidden, hidden)`, computed with the same `scale` (per frame, or the original's sum).
    Style { gram: Vec<f32>, scale: GramScale },
    /// The same Gram distance of the decoded motion's own encoding, `mean((G(Φ(V(H))) − G_s)²)`:
    /// the style of the motion an edit writes, where [`Term::Style`] measures the hidden units it
    /// moves, which the decoder and encoder do not map back onto themselves. One such term a cost.
    DecodedStyle { gram: Vec<f32>, scale: GramScale, encoder: Encoder },
}

impl Term {
    pub fn name(&self) -> &'static str {
        match self {
            Term::FootSliding { .. } => "foot_sliding",
            Term::BoneLengths { .. } => "bone_lengths",
            Term::Trajectory { .. } => "trajectory",
            Term::Pins(_) => "pins",
            Term::Known { .. } => "known",
            Term::Content { .. } => "content",
            Term::Style { .. } => "style",
            Term::DecodedStyle { .. } => "decoded_style",
        }
    }
}

/// A weighted sum of terms.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Cost {
    pub terms: Vec<(f32, Term)>,
}

impl Cost {
    /// The terms with weight 1 each, or, with `Quirks::Original`, the original's `multiconstraint`:
    /// their mean.
    pub fn of(terms: Vec<Term>, quirks: Quirks) -> Cost {
        let weight = match quirks {
            Quirks::Original => 1.0 / terms.len().max(1) as f32,
            Quirks::Corrected => 1.0,
        };
        Cost { terms: terms.into_iter().map(|t| (weight, t)).collect() }
    }
}

/// The 10 of the original's trajectory term, `10 · mean((V[66:69] − traj)²)`; the known-values term
/// takes the same factor.
pub const TRAJECTORY_SCALE: f32 = 10.0;

/// The feature channels the foot-sliding kernel reads.
pub fn feet() -> Feet {
    Feet { feet: layout::CONTACT_JOINTS.map(|j| layout::joint(j).start), root: root() }
}

/// The root's motion channels.
pub fn root() -> Root {
    Root { vx: layout::ROOT_VELOCITY.start, vz: layout::ROOT_VELOCITY.start + 1, yaw: layout::ROOT_YAW }
}

/// The canonical skeleton's bones with the given lengths per joint.
pub fn bones(lengths: &[f32]) -> Vec<Bone> {
    layout::bones()
        .map(|(j, child, parent)| Bone { child, parent, length: lengths.get(j).copied().unwrap_or(0.0) })
        .collect()
}

/// The canonical skeleton's own bone lengths, per joint.
pub fn canonical_lengths() -> Vec<f32> {
    (0..JOINTS).map(canonical::bone_length).collect()
}

/// Each bone's mean length over a clip's features `(frames, CHANNELS)`, per joint: the body a clip
/// already has, for edits that should keep it.
pub fn measured_lengths(features: &[f32]) -> Vec<f32> {
    known_lengths(features, None).into_iter().map(|l| l.unwrap_or(0.0)).collect()
}

/// Each bone's mean length over the frames where `mask` (frame-major, as the features; none: every
/// value) marks both of its joints known, per joint; `None` for a bone never seen whole.
pub fn known_lengths(features: &[f32], mask: Option<&[f32]>) -> Vec<Option<f32>> {
    let frames = features.len() / layout::CHANNELS;
    let at = |t: usize, j: usize| {
        let c = t * layout::CHANNELS + layout::joint(j).start;
        glam::Vec3::new(features[c], features[c + 1], features[c + 2])
    };
    let known =
        |t: usize, j: usize| mask.is_none_or(|m| m[t * layout::CHANNELS..][layout::joint(j)].iter().all(|&v| v > 0.5));
    (0..JOINTS)
        .map(|j| match canonical::PARENTS[j] {
            Some(p) if j >= 2 => {
                let seen: Vec<usize> = (0..frames).filter(|&t| known(t, j) && known(t, p)).collect();
                let sum: f64 = seen.iter().map(|&t| f64::from((at(t, j) - at(t, p)).length())).sum();
                (!seen.is_empty()).then(|| (sum / seen.len() as f64) as f32)
            }
            _ => Some(0.0),
        })
        .collect()
}

/// A channel range of frame-major features `(frames, CHANNELS)`, channel-major and padded to
/// `padded` frames by repeating the last: a term's per-frame target from a clip.
pub fn channels(data: &[f32], range: std::ops::Range<usize>, padded: usize) -> Vec<f32> {
    let frames = data.len() / layout::CHANNELS;
    range.flat_map(|c| (0..padded).map(move |t| data[t.min(frames - 1) * layout::CHANNELS + c])).collect()
}
