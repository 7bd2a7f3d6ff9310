//! What an editing graph binds and records: its buffers, and each cost term's value and gradient
//! dispatches, term by term, then the backward through the folded decoder to H.

use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::bone_length::{self, Bones};
use manifold_core::ops::gram::{self, GramScale};
use manifold_core::ops::pin::{self, Pins};
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{channel_mse, conv1d, foot_sliding, interleave, maxpool, root_path};
use manifold_core::{Dispatch, Gpu, Indices, Shape, Tensor};
use manifold_motion::layout::{self, CHANNELS};

use super::{HTerm, Statistics, fail};
use crate::cost::{self, Cost, TRAJECTORY_SCALE, Term};
use crate::decoder::Folded;
use crate::encoder::Encoder;
use crate::error::Result;

/// A graph's buffers: the hidden units and Adam's moments (the first H's gradient), the decoder's
/// weights and the statistics, the decoded phases and motion, and the gradients' scratch.
pub(super) struct Buffers {
    pub(super) hidden: Tensor,
    pub(super) moments: [Tensor; 3],
    pub(super) weight: Tensor,
    pub(super) bias: Tensor,
    pub(super) std: Tensor,
    pub(super) mean: Tensor,
    pub(super) phases: Tensor,
    pub(super) motion: Tensor,
    pub(super) dv: Tensor,
    pub(super) dphases: Tensor,
    pub(super) path: Tensor,
    pub(super) dpath: Tensor,
}

/// What the cost's terms recorded, for the graph to own.
#[derive(Default)]
pub(super) struct Recorded {
    pub(super) once: Vec<Dispatch>,
    pub(super) evaluate: Vec<Dispatch>,
    pub(super) v_gradient: Vec<Dispatch>,
    pub(super) h_terms: Vec<HTerm>,
    pub(super) keep: Vec<Tensor>,
    pub(super) bones: Vec<Bones>,
    pub(super) pins: Vec<Pins>,
    pub(super) switches: Vec<Indices>,
    pub(super) world: bool,
}

impl Buffers {
    /// Refused unless the decoder and statistics have [`CHANNELS`], `frames` is positive and even,
    /// and `h0` is the decoder's input for that many frames.
    pub(super) fn new(
        gpu: &Gpu,
        decoder: &Folded,
        Statistics { mean, std }: Statistics<'_>,
        h0: &[f32],
        frames: usize,
    ) -> Result<Buffers> {
        let channels = decoder.channels;
        if channels != CHANNELS || mean.len() != CHANNELS || std.len() != CHANNELS {
            return Err(fail(
                "decoder",
                format!("{channels} channels and {} statistics; expected {CHANNELS}", mean.len()),
            ));
        }
        if frames == 0 || frames % 2 != 0 {
            return Err(fail("clip", format!("{frames} frames; the editor needs a positive even count")));
        }
        let half = frames / 2;
        let hidden_shape = Shape::new(1, decoder.conv.c_in, half);
        if h0.len() != hidden_shape.len() {
            return Err(fail("hidden units", format!("{} values, expected {}", h0.len(), hidden_shape.len())));
        }
        let v_shape = Shape::new(1, channels, frames);
        let zeros = |s: Shape| Tensor::zeros(gpu, s);
        let upload = |data: &[f32], s: Shape| Tensor::from_slice(gpu, s, data);
        Ok(Buffers {
            hidden: upload(h0, hidden_shape)?,
            moments: [zeros(hidden_shape)?, zeros(hidden_shape)?, zeros(hidden_shape)?],
            weight: upload(&decoder.weight, Shape::new(1, 1, decoder.weight.len()))?,
            bias: upload(&decoder.bias, Shape::new(1, 1, decoder.bias.len()))?,
            std: upload(std, Shape::new(1, channels, 1))?,
            mean: upload(mean, Shape::new(1, channels, 1))?,
            phases: zeros(Shape::new(1, 2 * channels, half))?,
            motion: zeros(v_shape)?,
            dv: zeros(v_shape)?,
            dphases: zeros(Shape::new(1, 2 * channels, half))?,
            path: zeros(v_shape.with_channels(3))?,
            dpath: zeros(v_shape.with_channels(3))?,
        })
    }

    /// Each term's evaluation and gradient recorded, a decoded style's first: its gradient
    /// overwrites dV, so it comes before the terms that add to it.
    pub(super) fn record(
        &self,
        gpu: &Gpu,
        std: &[f32],
        losses: &Losses,
        frames: usize,
        cost: &Cost,
    ) -> Result<Recorded> {
        let mut r = Recorder {
            gpu,
            hidden: &self.hidden,
            motion: &self.motion,
            phases: &self.phases,
            std,
            dv: &self.dv,
            path: &self.path,
            dpath: &self.dpath,
            losses,
            frames,
            out: Recorded::default(),
        };
        let mut order: Vec<usize> = (0..cost.terms.len()).collect();
        order.sort_by_key(|&slot| !matches!(cost.terms[slot].1, Term::DecodedStyle { .. }));
        for slot in order {
            let (w, term) = &cost.terms[slot];
            r.add(slot, *w, term)?;
        }
        Ok(r.out)
    }

    /// The gradient with respect to H: the terms' on V back through the interleave and the conv
    /// (its weight blocking into `once`), then the terms on H itself added.
    pub(super) fn backward(
        &self,
        gpu: &Gpu,
        decoder: &Folded,
        mut gradient: Vec<Dispatch>,
        h_terms: &[HTerm],
        once: &mut Vec<Dispatch>,
    ) -> Result<Vec<Dispatch>> {
        let dh = &self.moments[0];
        let back_through_decoder = !gradient.is_empty();
        if back_through_decoder {
            gradient.push(interleave::backward(gpu, &self.dv, self.std.view(), &self.dphases)?);
            let [pad, block, conv] = conv1d::backward_input(gpu, decoder.conv, &self.dphases, self.weight.view(), dh)?;
            once.push(block);
            gradient.extend([pad, conv]);
        }
        for (k, term) in h_terms.iter().enumerate() {
            let accumulate = back_through_decoder || k > 0;
            let range = 0..self.hidden.shape().channels;
            match term {
                HTerm::Content { target, weight } => {
                    gradient.push(channel_mse::backward(gpu, &self.hidden, range, target, *weight, dh, accumulate)?)
                }
                HTerm::Style { target, gram: g, dgram, scale, weight } => {
                    gradient.push(gram::forward(gpu, *scale, &self.hidden, g)?);
                    gradient.push(channel_mse::backward(gpu, g, range, target, *weight, dgram, false)?);
                    gradient.push(gram::backward(gpu, *scale, &self.hidden, dgram, dh, accumulate)?);
                }
            }
        }
        if gradient.is_empty() {
            return Err(fail("cost", "no terms to minimise".into()));
        }
        Ok(gradient)
    }
}

/// What the cost terms record, term by term: their values' dispatches, their gradients with respect
/// to V (the first clears dV) and the terms on H, and the buffers those bind.
struct Recorder<'a> {
    gpu: &'a Gpu,
    hidden: &'a Tensor,
    motion: &'a Tensor,
    /// The decoder's normalised output, two phase planes `(2 CHANNELS, frames / 2)`.
    phases: &'a Tensor,
    std: &'a [f32],
    dv: &'a Tensor,
    path: &'a Tensor,
    dpath: &'a Tensor,
    losses: &'a Losses,
    frames: usize,
    /// What the terms have recorded so far.
    out: Recorded,
}

impl Recorder<'_> {
    fn upload(&self, what: &str, data: &[f32], shape: Shape) -> Result<Tensor> {
        if data.len() != shape.len() {
            return Err(fail(what, format!("{} values, expected {}", data.len(), shape.len())));
        }
        Ok(Tensor::from_slice(self.gpu, shape, data)?)
    }

    /// A term whose gradient adds into dV clears it first when it is the first.
    fn clear_first(&mut self) -> Result<()> {
        if self.out.v_gradient.is_empty() {
            let d = clear(self.gpu, self.motion, self.dv, &mut self.out.keep)?;
            self.out.v_gradient.push(d);
        }
        Ok(())
    }

    fn add(&mut self, slot: usize, w: f32, term: &Term) -> Result<()> {
        match term {
            Term::Trajectory { target } => self.trajectory(slot, w, target),
            Term::Known { target, weights } => self.known(slot, w, target, weights),
            Term::FootSliding { contacts } => self.foot_sliding(slot, w, contacts),
            Term::BoneLengths { lengths } => self.bone_lengths(slot, w, lengths),
            Term::Pins(list) => self.pins(slot, w, list),
            Term::Content { hidden: target } => self.content(slot, w, target),
            Term::Style { gram: target, scale } => self.style(slot, w, target, *scale),
            Term::DecodedStyle { gram: target, scale, encoder } => self.decoded_style(slot, w, target, *scale, encoder),
        }
    }

    /// The root's motion channels held to `target`, `(3, frames)`.
    fn trajectory(&mut self, slot: usize, w: f32, target: &[f32]) -> Result<()> {
        let (gpu, motion, dv, losses) = (self.gpu, self.motion, self.dv, self.losses);
        let t = self.upload("trajectory target", target, motion.shape().with_channels(3))?;
        let (range, weight) = (layout::ROOT_MOTION, w * TRAJECTORY_SCALE);
        let first = self.out.v_gradient.is_empty();
        self.out.evaluate.extend(channel_mse::forward(gpu, motion, range.clone(), &t, weight, losses, slot)?);
        self.out.v_gradient.push(channel_mse::backward(gpu, motion, range, &t, weight, dv, !first)?);
        self.out.keep.push(t);
        Ok(())
    }

    /// Every channel held to `target` where `weights` says it is known.
    fn known(&mut self, slot: usize, w: f32, target: &[f32], weights: &[f32]) -> Result<()> {
        let (gpu, motion, dv, losses) = (self.gpu, self.motion, self.dv, self.losses);
        let t = self.upload("known values", target, motion.shape())?;
        let k = self.upload("known values' weights", weights, motion.shape())?;
        let sum = weights.iter().map(|&x| f64::from(x)).sum::<f64>() as f32;
        let known = Some(channel_mse::Weights { values: &k, sum });
        let (all, weight) = (0..CHANNELS, w * TRAJECTORY_SCALE);
        let first = self.out.v_gradient.is_empty();
        let forward = channel_mse::forward_weighted(gpu, motion, all.clone(), &t, known, weight, losses, slot)?;
        self.out.evaluate.extend(forward);
        let backward = channel_mse::backward_weighted(gpu, motion, all, &t, known, weight, dv, !first)?;
        self.out.v_gradient.push(backward);
        self.out.keep.extend([t, k]);
        Ok(())
    }

    /// The feet held still where `contacts`, `(4, frames)`, says they are down.
    fn foot_sliding(&mut self, slot: usize, w: f32, contacts: &[f32]) -> Result<()> {
        let (gpu, motion, dv, losses) = (self.gpu, self.motion, self.dv, self.losses);
        let c = self.upload("contacts", contacts, motion.shape().with_channels(4))?;
        self.clear_first()?;
        self.out.evaluate.extend(foot_sliding::forward(gpu, cost::feet(), motion, &c, w, losses, slot)?);
        self.out.v_gradient.push(foot_sliding::backward(gpu, cost::feet(), motion, &c, w, dv)?);
        self.out.keep.push(c);
        Ok(())
    }

    /// Each bone held to its length in `lengths`.
    fn bone_lengths(&mut self, slot: usize, w: f32, lengths: &[f32]) -> Result<()> {
        let (gpu, motion, dv, losses) = (self.gpu, self.motion, self.dv, self.losses);
        let b = Bones::new(gpu, &cost::bones(lengths))?;
        self.clear_first()?;
        self.out.evaluate.extend(bone_length::forward(gpu, &b, motion, w, losses, slot)?);
        self.out.v_gradient.push(bone_length::backward(gpu, &b, motion, w, dv)?);
        self.out.bones.push(b);
        Ok(())
    }

    /// Joints pinned over frame ranges; a pin in world space also back through the root's path.
    fn pins(&mut self, slot: usize, w: f32, list: &[pin::Pin]) -> Result<()> {
        let (gpu, motion, dv, losses, frames) = (self.gpu, self.motion, self.dv, self.losses, self.frames);
        let weighted: Vec<_> = list.iter().map(|p| pin::Pin { weight: p.weight * w, ..*p }).collect();
        if let Some(p) = weighted.iter().find(|p| p.last >= frames || p.first > p.last) {
            let problem = format!("frames {}..={} outside the clip's 0..{frames}", p.first, p.last);
            return Err(fail("pin", problem));
        }
        let p = Pins::new(gpu, &weighted)?;
        self.clear_first()?;
        let (path, dpath) = (self.path, self.dpath);
        self.out.evaluate.extend(pin::forward(gpu, &p, motion, path, losses, slot)?);
        self.out.v_gradient.push(pin::backward(gpu, &p, motion, path, dv, dpath)?);
        if p.world() {
            self.out.world = true;
            self.out.v_gradient.push(root_path::backward(gpu, cost::root(), motion, path, dpath, dv)?);
        }
        self.out.pins.push(p);
        Ok(())
    }

    /// H held to `target`; its gradient is taken on H, after the decoder's.
    fn content(&mut self, slot: usize, w: f32, target: &[f32]) -> Result<()> {
        let hidden_shape = self.hidden.shape();
        let t = self.upload("content hidden units", target, hidden_shape)?;
        let range = 0..hidden_shape.channels;
        self.out.evaluate.extend(channel_mse::forward(self.gpu, self.hidden, range, &t, w, self.losses, slot)?);
        self.out.h_terms.push(HTerm::Content { target: t, weight: w });
        Ok(())
    }

    /// H's Gram matrix held to `target`; its gradient is taken on H, after the decoder's.
    fn style(&mut self, slot: usize, w: f32, target: &[f32], scale: GramScale) -> Result<()> {
        let gpu = self.gpu;
        let c = self.hidden.shape().channels;
        let gs = Shape::new(1, c, c);
        let t = self.upload("style Gram matrix", target, gs)?;
        let (g, dg) = (Tensor::zeros(gpu, gs)?, Tensor::zeros(gpu, gs)?);
        self.out.evaluate.push(gram::forward(gpu, scale, self.hidden, &g)?);
        self.out.evaluate.extend(channel_mse::forward(gpu, &g, 0..c, &t, w, self.losses, slot)?);
        self.out.h_terms.push(HTerm::Style { target: t, gram: g, dgram: dg, scale, weight: w });
        Ok(())
    }

    /// `w · mean((G(Φ(x)) − G_s)²)` with x the decoder's normalised output: x woven from the phase
    /// planes, the encoder's conv, ReLU and pool, the Gram; back through them to dV, which it
    /// overwrites (it is recorded first), the conv's kernel divided by std so that the gradient is
    /// with respect to V = x · std + mean.
    fn decoded_style(
        &mut self,
        slot: usize,
        w: f32,
        target: &[f32],
        scale: GramScale,
        encoder: &Encoder,
    ) -> Result<()> {
        let gpu = self.gpu;
        if !self.out.v_gradient.is_empty() {
            return Err(fail("cost", "one decoded-style term at most".into()));
        }
        let (channels, hidden) = (encoder.conv.c_in, encoder.conv.c_out);
        if channels != CHANNELS || encoder.weight.len() != encoder.conv.weight_len() || encoder.bias.len() != hidden {
            let problem =
                format!("{channels} channels, {} weights, {} biases", encoder.weight.len(), encoder.bias.len());
            return Err(fail("encoder", problem));
        }
        let x_shape = self.motion.shape();
        let a_shape = x_shape.with_channels(hidden);
        let p_shape = a_shape.with_frames(self.frames / 2);
        let g_shape = Shape::new(1, hidden, hidden);
        let flat = |v: &[f32]| Shape::new(1, 1, v.len());
        let t = self.upload("style Gram matrix", target, g_shape)?;
        let weight = self.upload("encoder weight", &encoder.weight, flat(&encoder.weight))?;
        let back = encoder.unnormalised(self.std);
        let back = self.upload("encoder weight", &back, flat(&back))?;
        let bias = self.upload("encoder bias", &encoder.bias, flat(&encoder.bias))?;
        let ones = self.upload("ones", &[1.0; CHANNELS], Shape::new(1, CHANNELS, 1))?;
        let zeros = Tensor::zeros(gpu, Shape::new(1, CHANNELS, 1))?;
        let [x, a, r, p, g, dg, dp, dr, da] =
            [x_shape, a_shape, a_shape, p_shape, g_shape, g_shape, p_shape, a_shape, a_shape]
                .map(|s| Tensor::zeros(gpu, s));
        let [x, a, r, p, g, dg, dp, dr, da] = [x?, a?, r?, p?, g?, dg?, dp?, dr?, da?];
        let argmax = Indices::zeros(gpu, p_shape.len())?;
        let mut encode = |list: &mut Vec<Dispatch>| -> Result<()> {
            list.push(interleave::forward(gpu, self.phases, ones.view(), zeros.view(), &x)?);
            let [pad, block, conv] = conv1d::forward(gpu, encoder.conv, &x, weight.view(), bias.view(), &a)?;
            self.out.once.push(block);
            list.extend([pad, conv, activation::forward(gpu, Activation::Relu, &a, &r)?]);
            list.push(maxpool::forward(gpu, &r, &p, &argmax)?);
            list.push(gram::forward(gpu, scale, &p, &g)?);
            Ok(())
        };
        let (mut evaluate, mut gradient) = (Vec::new(), Vec::new());
        encode(&mut evaluate)?;
        encode(&mut gradient)?;
        evaluate.extend(channel_mse::forward(gpu, &g, 0..hidden, &t, w, self.losses, slot)?);
        gradient.push(channel_mse::backward(gpu, &g, 0..hidden, &t, w, &dg, false)?);
        gradient.push(gram::backward(gpu, scale, &p, &dg, &dp, false)?);
        gradient.push(maxpool::backward(gpu, &dp, &argmax, &dr)?);
        gradient.push(activation::backward(gpu, Activation::Relu, &a, &dr, &da)?);
        let [pad, block, conv] = conv1d::backward_input(gpu, encoder.conv, &da, back.view(), self.dv)?;
        self.out.once.push(block);
        gradient.extend([pad, conv]);
        self.out.evaluate.extend(evaluate);
        self.out.v_gradient.extend(gradient);
        self.out.keep.extend([t, weight, back, bias, ones, zeros, x, a, r, p, g, dg, dp, dr, da]);
        self.out.switches.push(argmax);
        Ok(())
    }
}

/// A dispatch that zeroes dV: the channel MSE's backward with weight 0 over the root's channels,
/// which writes every element (0 outside its range).
fn clear(gpu: &Gpu, motion: &Tensor, dv: &Tensor, keep: &mut Vec<Tensor>) -> Result<Dispatch> {
    let range = layout::ROOT_MOTION;
    let zero = Tensor::zeros(gpu, motion.shape().with_channels(range.len()))?;
    let d = channel_mse::backward(gpu, motion, range, &zero, 0.0, dv, false)?;
    keep.push(zero);
    Ok(d)
}
