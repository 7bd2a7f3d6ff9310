//! A clip edited in overlapping chunks, each as long as the device's buffers hold, and blended.

use std::ops::Range;
use std::time::Instant;

use glam::{Quat, Vec3};
use manifold_core::Gpu;
use manifold_core::ops::pin::{Pin, Space};
use manifold_editor::decoder::Folded;
use manifold_editor::{Cost, EDIT_ADAM, EditGraph, Statistics, Term, chunks, cost};
use manifold_model::manifold::Manifold;
use manifold_motion::canonical;
use manifold_motion::features::{self, Placement};
use manifold_motion::layout::{self, CHANNELS};

/// Frames two chunks of a long clip share.
const OVERLAP: usize = 120;

/// The root's world path (θ, tx, tz per frame) of features, as the editor's world pins see it.
fn root_path(data: &[f32]) -> Vec<(f32, Vec3)> {
    let world = features::to_world(data, Placement::default(), false);
    let mut heading = 0.0f32;
    (0..data.len() / CHANNELS)
        .map(|t| {
            let here = (heading, world[t * canonical::JOINTS]);
            heading -= data[t * CHANNELS + layout::ROOT_YAW];
            here
        })
        .collect()
}

/// A pin as a chunk starting at `range.start` sees it: its frames shifted, clipped to the chunk, and
/// a world target moved into the chunk's own world (which starts at the chunk's first frame).
fn within(pin: &Pin, range: &Range<usize>, path: &[(f32, Vec3)]) -> Option<Pin> {
    let (first, last) = (pin.first.max(range.start), pin.last.min(range.end - 1));
    if first > last {
        return None;
    }
    let mut target = pin.target;
    if pin.space == Space::World {
        let (heading, origin) = path[range.start];
        let flat = Quat::from_rotation_y(-heading) * (Vec3::new(target[0], 0.0, target[2]) - origin);
        target = [flat.x, target[1], flat.z];
    }
    Some(Pin { first: first - range.start, last: last - range.start, target, ..*pin })
}

/// A clip edited in chunks: its projection, the edit, and each term's value before and after
/// (weighted by each chunk's share of the clip; the chunks that hold pins have one term more).
pub struct Edited {
    pub projected: Vec<f32>,
    pub edited: Vec<f32>,
    pub names: Vec<&'static str>,
    pub before: Vec<f32>,
    pub after: Vec<f32>,
    pub seconds: f64,
    pub chunks: usize,
}

/// What a fix keeps of a broken capture: its values and their mask (see [`manifold_editor::fill`]),
/// frame-major.
#[derive(Clone, Copy)]
pub struct Known<'a> {
    pub values: &'a [f32],
    pub mask: &'a [f32],
}

/// What [`edit_features`] edits, and how: `data` (frame-major features) projected onto the manifold
/// and edited for `iterations`, the contacts of `labels` still (`data` itself unless given), bones
/// at `lengths`, the trajectory of `labels`, `pins`, and the `known` values; in chunks of at most
/// `max` frames.
#[derive(Clone, Copy)]
pub struct Request<'a> {
    pub data: &'a [f32],
    pub labels: Option<&'a [f32]>,
    pub known: Option<Known<'a>>,
    pub pins: &'a [Pin],
    pub lengths: &'a [f32],
    pub iterations: usize,
    pub max: usize,
}

/// The edit `request` asks for, its chunks blended where they overlap. The contacts come back as
/// those of its labels.
pub fn edit_features(gpu: &Gpu, model: &Manifold, decoder: &Folded, request: &Request<'_>) -> anyhow::Result<Edited> {
    let data = request.data;
    let frames = data.len() / CHANNELS;
    let labels = request.labels.unwrap_or(data);
    let chunks = chunks::plan(frames, request.max, OVERLAP.min(request.max / 4))?;
    let path = root_path(labels);
    let mut sums = Sums::default();
    let (mut projected, mut edited) = (Vec::new(), Vec::new());
    let clock = Instant::now();
    for range in &chunks {
        let (hidden, padded) = model.encode(gpu, &data[range.start * CHANNELS..range.end * CHANNELS])?;
        let terms = chunk_terms(request, labels, &path, range, padded);
        let (mean, std) = (&model.checkpoint.mean, &model.checkpoint.std);
        let cost = Cost::of(terms, model.quirks());
        let mut graph = EditGraph::new(gpu, decoder, Statistics { mean, std }, &hidden, padded, &cost, EDIT_ADAM)?;
        sums.widen(graph.term_names());
        let share = range.len() as f32 / frames as f32;
        Sums::add(&mut sums.before, share, &graph.cost(gpu)?);
        let mut motion = graph.motion(gpu)?;
        motion.truncate(range.len() * CHANNELS);
        projected.push(motion);
        graph.run(gpu, request.iterations, 0)?;
        Sums::add(&mut sums.after, share, &graph.cost(gpu)?);
        let mut motion = graph.motion(gpu)?;
        motion.truncate(range.len() * CHANNELS);
        edited.push(motion);
    }
    let seconds = clock.elapsed().as_secs_f64();
    let keep_labels = |mut out: Vec<f32>| {
        for t in 0..frames {
            out[t * CHANNELS..][layout::REFERENCE].fill(0.0);
            for c in layout::CONTACTS {
                out[t * CHANNELS + c] = labels[t * CHANNELS + c];
            }
        }
        out
    };
    Ok(Edited {
        projected: keep_labels(chunks::blend(frames, CHANNELS, &chunks, &projected)?),
        edited: keep_labels(chunks::blend(frames, CHANNELS, &chunks, &edited)?),
        names: sums.names,
        before: sums.before,
        after: sums.after,
        seconds,
        chunks: chunks.len(),
    })
}

/// The terms of the chunk `range` of `request`, whose features the encoder padded to `padded`
/// frames: its labels' contacts still, the bones, its labels' trajectory, the pins within it, and
/// its known values.
fn chunk_terms(
    request: &Request<'_>,
    labels: &[f32],
    path: &[(f32, Vec3)],
    range: &Range<usize>,
    padded: usize,
) -> Vec<Term> {
    let part = &labels[range.start * CHANNELS..range.end * CHANNELS];
    let mut terms = vec![
        Term::FootSliding { contacts: cost::channels(part, layout::CONTACTS, padded) },
        Term::BoneLengths { lengths: request.lengths.to_vec() },
        Term::Trajectory { target: cost::channels(part, layout::ROOT_MOTION, padded) },
    ];
    let local: Vec<Pin> = request.pins.iter().filter_map(|pin| within(pin, range, path)).collect();
    if !local.is_empty() {
        terms.push(Term::Pins(local));
    }
    if let Some(Known { values, mask }) = request.known {
        let (values, mask) = (
            &values[range.start * CHANNELS..range.end * CHANNELS],
            &mask[range.start * CHANNELS..range.end * CHANNELS],
        );
        terms.push(Term::Known {
            target: cost::channels(values, 0..CHANNELS, padded),
            weights: cost::channels(mask, 0..CHANNELS, padded),
        });
    }
    terms
}

/// Each term's value before and after the edit, summed over the chunks by their share of the clip.
#[derive(Default)]
struct Sums {
    names: Vec<&'static str>,
    before: Vec<f32>,
    after: Vec<f32>,
}

impl Sums {
    /// The names of a chunk's terms, taken where it has more than any chunk before (a chunk that
    /// holds pins has one term more).
    fn widen(&mut self, names: &[&'static str]) {
        if names.len() > self.names.len() {
            self.names = names.to_vec();
            self.before.resize(names.len(), 0.0);
            self.after.resize(names.len(), 0.0);
        }
    }

    fn add(sums: &mut [f32], share: f32, values: &[f32]) {
        values.iter().zip(sums).for_each(|(v, sum)| *sum += share * v);
    }
}
