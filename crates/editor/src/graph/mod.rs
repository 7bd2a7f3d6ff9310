//! The editing graph (spec §1.10): the folded decoder at inference, its backward to the hidden units
//! only, the cost terms and their gradients, and Adam on H, built once for a model, a cost and a
//! frame count, and recorded into as few submits as the device allows.
//!
//! One iteration is: H → conv (folded decoder) → interleave (× std + mean) = V; the terms' gradients
//! with respect to V (the first clears dV); back through interleave and the conv to dH (plus the
//! content term); one Adam step. The cost values are computed only when asked (a trace, or the end).

use manifold_core::ops::adam::{self, Adam};
use manifold_core::ops::bone_length::Bones;
use manifold_core::ops::gram::GramScale;
use manifold_core::ops::pin::Pins;
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{conv1d, interleave, root_path};
use manifold_core::{Dispatch, Gpu, Indices, Tensor};
use manifold_motion::layout::CHANNELS;

use crate::cost::{self, Cost};
use crate::decoder::Folded;
use crate::error::{Error, Result};

mod record;

use record::Buffers;

/// Adam on the hidden units as the original edits (spec §1.10): lr 0.01, β (0.9, 0.999), ε 1e-5.
pub const EDIT_ADAM: Adam = Adam { lr: 0.01, beta1: 0.9, beta2: 0.999, eps: 1e-5 };

/// Iterations recorded into one submit at most, so one command buffer never runs for long.
pub const ITERATIONS_PER_SUBMIT: usize = 50;

/// The cost terms' values after some iterations.
#[derive(Clone, Debug, PartialEq)]
pub struct TracePoint {
    pub iteration: u64,
    /// Each term's weighted value, in the cost's order.
    pub terms: Vec<f32>,
}

/// The normalisation the decoder's output is mapped out of: `V = dec(H) · std + mean`.
#[derive(Clone, Copy, Debug)]
pub struct Statistics<'a> {
    pub mean: &'a [f32],
    pub std: &'a [f32],
}

pub struct EditGraph {
    frames: usize,
    hidden: Tensor,
    motion: Tensor,
    decode: Vec<Dispatch>,
    gradient: Vec<Dispatch>,
    evaluate: Vec<Dispatch>,
    once: Vec<Dispatch>,
    adam: Vec<Dispatch>,
    settings: Adam,
    /// H's gradient and Adam's moments, bound by every Adam dispatch.
    moments: [Tensor; 3],
    losses: Losses,
    names: Vec<&'static str>,
    steps: u64,
    // Buffers the dispatches bind.
    _keep: (Vec<Tensor>, Vec<Bones>, Vec<Pins>, Vec<Indices>),
}

/// A term on H itself, whose gradient is added after the decoder's.
enum HTerm {
    Content { target: Tensor, weight: f32 },
    Style { target: Tensor, gram: Tensor, dgram: Tensor, scale: GramScale, weight: f32 },
}

fn fail(what: &str, problem: String) -> Error {
    Error::Input { what: what.to_string(), problem }
}

impl EditGraph {
    /// A graph for a clip of `frames` frames (even) starting from hidden units `h0` `(hidden,
    /// frames / 2)`, decoded by `decoder` and mapped out of normalised space by `statistics`.
    pub fn new(
        gpu: &Gpu,
        decoder: &Folded,
        statistics: Statistics<'_>,
        h0: &[f32],
        frames: usize,
        cost: &Cost,
        settings: Adam,
    ) -> Result<EditGraph> {
        let b = Buffers::new(gpu, decoder, statistics, h0, frames)?;
        // Decode: the weight blocking runs once; the padding and the conv every iteration.
        let [pad, block, conv] =
            conv1d::forward(gpu, decoder.conv, &b.hidden, b.weight.view(), b.bias.view(), &b.phases)?;
        let mut once = vec![block];
        let mut decode = vec![pad, conv, interleave::forward(gpu, &b.phases, b.std.view(), b.mean.view(), &b.motion)?];
        let losses = Losses::new(gpu, cost.terms.len().max(1))?;
        let recorded = b.record(gpu, statistics.std, &losses, frames, cost)?;
        once.extend(recorded.once);
        if recorded.world {
            decode.push(root_path::forward(gpu, cost::root(), &b.motion, &b.path)?);
        }
        let gradient = b.backward(gpu, decoder, recorded.v_gradient, &recorded.h_terms, &mut once)?;
        let mut keep = recorded.keep;
        for term in recorded.h_terms {
            match term {
                HTerm::Content { target, .. } => keep.push(target),
                HTerm::Style { target, gram, dgram, .. } => keep.extend([target, gram, dgram]),
            }
        }
        let Buffers { hidden, moments, motion, weight, bias, std, mean, phases, dv, dphases, path, dpath } = b;
        keep.extend([weight, bias, std, mean, phases, dv, dphases, path, dpath]);
        Ok(EditGraph {
            frames,
            hidden,
            motion,
            decode,
            gradient,
            evaluate: recorded.evaluate,
            once,
            adam: Vec::new(),
            settings,
            moments,
            losses,
            names: cost.terms.iter().map(|(_, t)| t.name()).collect(),
            steps: 0,
            _keep: (keep, recorded.bones, recorded.pins, recorded.switches),
        })
    }

    /// The longest clip one graph takes on this device: its largest buffer, the decoder's padded
    /// hidden units, holds `hidden` channels at half rate; a margin covers the convolution's padding.
    pub fn max_frames(gpu: &Gpu, hidden: usize) -> usize {
        let per_frame = (hidden * 4 / 2).max(CHANNELS * 4 * 2) as u64;
        let frames = gpu.max_binding_bytes() / per_frame;
        (frames.saturating_sub(64) as usize) & !1
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The terms' names, in the order [`TracePoint::terms`] lists them.
    pub fn term_names(&self) -> &[&'static str] {
        &self.names
    }

    pub fn iterations(&self) -> u64 {
        self.steps
    }

    /// Dispatches recorded per iteration.
    pub fn dispatches_per_iteration(&self) -> usize {
        self.decode.len() + self.gradient.len() + 1
    }

    /// Builds the Adam dispatches of the next `iterations` steps ahead of [`EditGraph::run`], which
    /// otherwise builds them as it first needs them.
    pub fn reserve(&mut self, gpu: &Gpu, iterations: usize) -> Result<()> {
        self.adam_for(gpu, self.steps + iterations as u64)
    }

    fn adam_for(&mut self, gpu: &Gpu, t: u64) -> Result<()> {
        while self.adam.len() < t as usize {
            let step = self.adam.len() as u64 + 1;
            let [dh, m, v] = &self.moments;
            let views = [self.hidden.view(), dh.view(), m.view(), v.view()];
            self.adam.push(adam::step_views(gpu, self.settings, views, step)?);
        }
        Ok(())
    }

    /// Runs `iterations` more Adam steps on H, at most [`ITERATIONS_PER_SUBMIT`] to a submit. With
    /// `trace_every` > 0 it also evaluates the cost after every that many iterations.
    pub fn run(&mut self, gpu: &Gpu, iterations: usize, trace_every: usize) -> Result<Vec<TracePoint>> {
        let mut trace = Vec::new();
        let mut done = 0;
        self.adam_for(gpu, self.steps + iterations as u64)?;
        while done < iterations {
            let mut chunk = ITERATIONS_PER_SUBMIT.min(iterations - done);
            if trace_every > 0 {
                chunk = chunk.min(trace_every - (self.steps as usize % trace_every));
            }
            let mut list: Vec<&Dispatch> = Vec::new();
            if self.steps == 0 {
                list.extend(&self.once);
            }
            for k in 0..chunk as u64 {
                list.extend(self.decode.iter().chain(&self.gradient));
                list.push(&self.adam[(self.steps + k) as usize]);
            }
            gpu.submit(list)?;
            self.steps += chunk as u64;
            done += chunk;
            if trace_every > 0 && self.steps as usize % trace_every == 0 {
                let terms = self.cost(gpu)?;
                trace.push(TracePoint { iteration: self.steps, terms });
            }
        }
        gpu.wait()?;
        Ok(trace)
    }

    /// The cost terms' weighted values at the current H.
    pub fn cost(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        let mut list: Vec<&Dispatch> = Vec::new();
        if self.steps == 0 {
            list.extend(&self.once);
        }
        list.extend(self.decode.iter().chain(&self.evaluate));
        gpu.run(list)?;
        let mut values = self.losses.read(gpu)?;
        values.truncate(self.names.len());
        Ok(values)
    }

    /// dCost/dH at the current H, without a step.
    pub fn gradient(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        let mut list: Vec<&Dispatch> = Vec::new();
        if self.steps == 0 {
            list.extend(&self.once);
        }
        list.extend(self.decode.iter().chain(&self.gradient));
        gpu.run(list)?;
        Ok(self.moments[0].download(gpu)?)
    }

    /// V(H) at the current H, frame-major `(frames, CHANNELS)`, in feature units.
    pub fn motion(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        let mut list: Vec<&Dispatch> = Vec::new();
        if self.steps == 0 {
            list.extend(&self.once);
        }
        list.extend(&self.decode);
        gpu.run(list)?;
        let v = self.motion.download(gpu)?;
        let mut out = vec![0.0; v.len()];
        for c in 0..CHANNELS {
            for t in 0..self.frames {
                out[t * CHANNELS + c] = v[c * self.frames + t];
            }
        }
        Ok(out)
    }

    /// The current hidden units `(hidden, frames / 2)`.
    pub fn hidden(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        Ok(self.hidden.download(gpu)?)
    }
}
