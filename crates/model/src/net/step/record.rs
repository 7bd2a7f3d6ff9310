//! A training step while it is recorded: the layers forward, the loss terms, the layers backward,
//! and the bone term's clean pass, each layer's dispatches appended as it goes.

use manifold_core::ops::bone_length::{self, Bones, Target};
use manifold_core::ops::conv1d;
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{activation, bias, dropout, l1, maxpool, mse};
use manifold_core::{Dispatch, Gpu, Indices, ParamStore, Part, Result, Seed, Shape, Tensor};

use super::Random;
use crate::net::{BoneTerm, Layer, Objective, Store, Stores, copy_into, step_seed};

/// A training step while it is recorded: the activations, the pools' switches and the dispatches
/// so far, forward, then the loss terms, then backward.
pub(super) struct Recorder<'a> {
    gpu: &'a Gpu,
    stores: Stores<'a>,
    seed: Seed,
    /// `values[at[i]]` is layer i's input (a bias works in place, so shares it); `values[0]` the
    /// batch.
    pub(super) values: Vec<Tensor>,
    pub(super) at: Vec<usize>,
    /// Per layer, its switches' index in `argmaxes` (pools only).
    switches: Vec<Option<usize>>,
    pub(super) argmaxes: Vec<Indices>,
    pub(super) dispatches: Vec<Dispatch>,
    pub(super) randoms: Vec<(usize, Random)>,
    /// The random layers counted so far.
    k: usize,
}

impl<'a> Recorder<'a> {
    pub(super) fn new(gpu: &'a Gpu, stores: Stores<'a>, seed: Seed, shape: Shape) -> Result<Self> {
        Ok(Recorder {
            gpu,
            stores,
            seed,
            values: vec![Tensor::zeros(gpu, shape)?],
            at: vec![0],
            switches: Vec::new(),
            argmaxes: Vec::new(),
            dispatches: Vec::new(),
            randoms: Vec::new(),
            k: 0,
        })
    }

    /// Every layer's forward dispatch, the random ones with step 1's seeds (reset every step).
    pub(super) fn forward(&mut self, layers: &[Layer]) -> Result<()> {
        let (gpu, stores, seed) = (self.gpu, self.stores, self.seed);
        for layer in layers {
            let x = self.at[self.at.len() - 1];
            let out_shape = layer.output(self.values[x].shape());
            let y = if matches!(layer, Layer::Bias { .. }) {
                x
            } else {
                self.values.push(Tensor::zeros(gpu, out_shape)?);
                self.values.len() - 1
            };
            let (xt, yt) = (&self.values[x], &self.values[y]);
            let (d, k) = (&mut self.dispatches, self.k);
            let mut switch = None;
            match layer {
                Layer::Dropout(layer) => {
                    self.randoms.push((d.len(), Random::Dropout { shape: xt.shape(), dropout: layer.clone(), k }));
                    d.push(dropout::forward(gpu, layer, step_seed(seed, 1, k), xt, yt)?);
                }
                Layer::Conv { conv, weight, bias, store } => {
                    let (w, b) = (stores.view(*store, Part::Value, weight)?, stores.view(*store, Part::Value, bias)?);
                    d.extend(conv1d::forward(gpu, *conv, xt, w, b, yt)?);
                }
                Layer::TiedConv { conv, weight, store } => {
                    let w = stores.view(*store, Part::Value, weight)?;
                    d.extend(conv1d::backward_input(gpu, *conv, xt, w, yt)?);
                }
                Layer::Bias { name, scale, store, .. } => {
                    d.push(bias::forward(gpu, yt, stores.view(*store, Part::Value, name)?, *scale)?);
                }
                Layer::Act(kind) => d.push(activation::forward(gpu, *kind, xt, yt)?),
                Layer::Pool => {
                    self.argmaxes.push(Indices::zeros(gpu, out_shape.len())?);
                    switch = Some(self.argmaxes.len() - 1);
                    d.push(maxpool::forward(gpu, xt, yt, &self.argmaxes[self.argmaxes.len() - 1])?);
                }
                Layer::Depool => {
                    self.randoms.push((d.len(), Random::Depool { pairs: xt.len(), k }));
                    d.push(depool::forward(gpu, Depool::Random(step_seed(seed, 1, k)), xt, yt)?);
                }
                Layer::Spread => d.push(depool::forward(gpu, Depool::Spread, xt, yt)?),
            }
            self.switches.push(switch);
            if layer.random() {
                self.k += 1;
            }
            self.at.push(y);
        }
        Ok(())
    }

    /// The loss terms on the output `values[out]` against `target` (the input where there is
    /// none): reconstruction, then each weight penalty, the activation penalty, the bones (their
    /// slot kept, but left to the clean pass, without `bones_here`); and the output's gradient.
    pub(super) fn losses(
        &mut self,
        objective: &Objective,
        out: usize,
        target: Option<&Tensor>,
        bones_here: bool,
    ) -> Result<LossTerms> {
        let (gpu, own) = (self.gpu, self.stores.own);
        let (values, d) = (&self.values, &mut self.dispatches);
        let target = target.unwrap_or(&values[0]);
        let terms = 1
            + objective.weight_l1.len()
            + usize::from(objective.activation_l1.is_some())
            + usize::from(objective.bone_lengths.is_some());
        let losses = Losses::new(gpu, terms)?;
        d.extend(mse::forward(gpu, &values[out], target, 1.0, &losses, 0)?);
        for (slot, (name, scale)) in objective.weight_l1.iter().enumerate() {
            d.extend(l1::forward(gpu, own.view(Part::Value, name)?, *scale, &losses, 1 + slot)?);
        }
        if let Some((index, scale)) = objective.activation_l1 {
            let h = &values[self.at[index + 1]];
            let slot = 1 + objective.weight_l1.len();
            d.extend(l1::forward(gpu, h.view(), scale, &losses, slot)?);
        }
        let bones = match &objective.bone_lengths {
            Some(term) if bones_here => Some((Bones::mapped(gpu, &term.bones, &term.gain, &term.offset)?, term.weight)),
            _ => None,
        };
        if let Some((bones, weight)) = &bones {
            let target = Target::Matching(target);
            d.extend(bone_length::forward_to(gpu, bones, &values[out], target, *weight, &losses, terms - 1)?);
        }
        let dy = Tensor::zeros(gpu, values[out].shape())?;
        d.push(mse::backward(gpu, &values[out], target, 1.0, &dy)?);
        if let Some((bones, weight)) = &bones {
            let target = Target::Matching(target);
            d.push(bone_length::backward_to(gpu, bones, &values[out], target, *weight, &dy)?);
        }
        Ok(LossTerms { losses, terms, bones: bones.map(|(b, _)| b), dy })
    }

    /// Every layer's backward dispatches from the output's gradient `dy`, last layer first: its
    /// parameters' gradients, then its input's while an earlier layer still trains; then the
    /// weight penalties' gradients. A parameter gradient is overwritten by the first layer that
    /// writes it (`written` says which have been) and added to by the rest, the clean pass's
    /// included. Returns the gradients and zero biases the dispatches use.
    pub(super) fn backward(
        &mut self,
        layers: &[Layer],
        objective: &Objective,
        out: usize,
        dy: Tensor,
        written: &mut Written,
    ) -> Result<Vec<Tensor>> {
        let (gpu, stores) = (self.gpu, self.stores);
        let own = stores.own;
        // `grads[at[i]]` is the gradient of layer i's input, once computed.
        let mut grads: Vec<Option<Tensor>> = (0..self.values.len()).map(|_| None).collect();
        grads[out] = Some(dy);
        let mut kept = Vec::new();
        let zero_bias = zero_biases(gpu, layers)?;
        let mut tied = zero_bias.len();
        for (i, layer) in layers.iter().enumerate().rev() {
            if layer.random() {
                self.k -= 1;
            }
            let (values, at, d) = (&self.values, &self.at, &mut self.dispatches);
            if let Some((index, scale)) = objective.activation_l1
                && index == i
            {
                let g = grads[at[i + 1]].as_ref().expect("gradient of a later layer");
                d.push(l1::backward(gpu, values[at[i + 1]].view(), scale, g.view())?);
            }
            let (x, y) = (at[i], at[i + 1]);
            let dy = grads[y].take().expect("gradient of a later layer");
            let xt = &values[x];
            parameter_gradients(gpu, own, layer, xt, &dy, written, d)?;
            if let Layer::TiedConv { .. } = layer {
                tied -= 1;
            }
            // The input gradient, while an earlier layer still has parameters to train.
            if !layers[..i].iter().any(Layer::trains) {
                kept.push(dy);
                break;
            }
            if let Layer::Bias { .. } = layer {
                // In place: the gradient passes through unchanged.
                grads[x] = Some(dy);
                continue;
            }
            let dx = Tensor::zeros(gpu, xt.shape())?;
            self.input_gradient(i, layer, &dy, &dx, zero_bias.get(tied))?;
            kept.push(dy);
            grads[x] = Some(dx);
        }
        for (name, scale) in &objective.weight_l1 {
            let d = &mut self.dispatches;
            d.push(l1::backward(gpu, own.view(Part::Value, name)?, *scale, own.view(Part::Grad, name)?)?);
        }
        kept.extend(zero_bias);
        Ok(kept)
    }

    /// Layer `i`'s input gradient into `dx` from its output's `dy`, recorded; a tied conv runs
    /// forward with its transposed kernel and `zero_bias`.
    fn input_gradient(
        &mut self,
        i: usize,
        layer: &Layer,
        dy: &Tensor,
        dx: &Tensor,
        zero_bias: Option<&Tensor>,
    ) -> Result<()> {
        let (gpu, stores, seed, k) = (self.gpu, self.stores, self.seed, self.k);
        let (xt, d) = (&self.values[self.at[i]], &mut self.dispatches);
        match layer {
            Layer::Dropout(layer) => {
                self.randoms.push((d.len(), Random::Dropout { shape: xt.shape(), dropout: layer.clone(), k }));
                d.push(dropout::backward(gpu, layer, step_seed(seed, 1, k), dy, dx)?);
            }
            Layer::Conv { conv, weight, store, .. } => {
                let w = stores.view(*store, Part::Value, weight)?;
                d.extend(conv1d::backward_input(gpu, *conv, dy, w, dx)?);
            }
            Layer::TiedConv { conv, weight, store } => {
                let w = stores.view(*store, Part::Value, weight)?;
                let bias = zero_bias.expect("a zero bias for each tied conv");
                d.extend(conv1d::forward(gpu, *conv, dy, w, bias.view(), dx)?);
            }
            Layer::Act(kind) => d.push(activation::backward(gpu, *kind, xt, dy, dx)?),
            Layer::Pool => {
                let argmax = &self.argmaxes[self.switches[i].expect("a pool's switches")];
                d.push(maxpool::backward(gpu, dy, argmax, dx)?);
            }
            Layer::Depool => {
                self.randoms.push((d.len(), Random::Depool { pairs: dx.len(), k }));
                d.push(depool::backward(gpu, Depool::Random(step_seed(seed, 1, k)), dy, dx)?);
            }
            Layer::Spread => d.push(depool::backward(gpu, Depool::Spread, dy, dx)?),
            Layer::Bias { .. } => unreachable!("a bias passes its gradient through in place"),
        }
        Ok(())
    }
}

/// A zero bias for each tied conv of `layers`, in order: a tied conv's input gradient is the
/// forward conv with the transposed kernel and no bias.
fn zero_biases(gpu: &Gpu, layers: &[Layer]) -> Result<Vec<Tensor>> {
    layers
        .iter()
        .filter_map(|l| match l {
            Layer::TiedConv { conv, .. } => Some(Tensor::zeros(gpu, Shape::new(1, conv.c_out, 1))),
            _ => None,
        })
        .collect()
}

impl<'a> Recorder<'a> {
    /// The clean pass of `layers` on this recording's batch, for the bone term `term` against
    /// `target` into loss `slot`: a copy of the batch, forward as [`super::infer`] runs it, the
    /// term, and backward, its parameter gradients added to the training pass's (`written`). Its
    /// dispatches are to run after this recording's; returns it and the bones it reads.
    pub(super) fn clean_pass(
        &self,
        layers: &[Layer],
        term: &BoneTerm,
        target: &Tensor,
        (losses, slot): (&Losses, usize),
        written: &mut Written,
    ) -> Result<(Recorder<'a>, Bones)> {
        let mut c = Recorder::new(self.gpu, self.stores, self.seed, self.values[0].shape())?;
        let pass = inferred_layers(layers);
        c.dispatches.push(copy_into(self.gpu, &self.values[0], &c.values[0])?);
        c.forward(&pass)?;
        let out = c.at[pass.len()];
        let (bones, dy) = c.bone_term(term, out, target, losses, slot)?;
        let kept = c.backward(&pass, &Objective::default(), out, dy, written)?;
        c.values.extend(kept);
        Ok((c, bones))
    }

    /// The clean pass's bone term on `values[out]` against `target`, into loss `slot`, and the
    /// output's gradient (the term's alone: the clean pass has no reconstruction term). The bone
    /// kernel adds to the gradient, so it is cleared first, every step, from a tensor of zeros
    /// (kept with the activations).
    fn bone_term(
        &mut self,
        term: &BoneTerm,
        out: usize,
        target: &Tensor,
        losses: &Losses,
        slot: usize,
    ) -> Result<(Bones, Tensor)> {
        let gpu = self.gpu;
        let (values, d) = (&mut self.values, &mut self.dispatches);
        let shape = values[out].shape();
        let bones = Bones::mapped(gpu, &term.bones, &term.gain, &term.offset)?;
        let target = Target::Matching(target);
        d.extend(bone_length::forward_to(gpu, &bones, &values[out], target, term.weight, losses, slot)?);
        let (dy, zeros) = (Tensor::zeros(gpu, shape)?, Tensor::zeros(gpu, shape)?);
        d.push(copy_into(gpu, &zeros, &dy)?);
        d.push(bone_length::backward_to(gpu, &bones, &values[out], target, term.weight, &dy)?);
        values.push(zeros);
        Ok((bones, dy))
    }
}

/// `layers` as [`super::infer`] runs them: without dropout, every depool the spread one.
fn inferred_layers(layers: &[Layer]) -> Vec<Layer> {
    layers
        .iter()
        .filter(|layer| !matches!(layer, Layer::Dropout(_)))
        .map(|layer| match layer {
            Layer::Depool => Layer::Spread,
            other => other.clone(),
        })
        .collect()
}

/// What [`Recorder::losses`] records: the terms' sums and their count, the bones the bone term
/// reads (kept alive with the dispatches), and the output's gradient.
pub(super) struct LossTerms {
    pub(super) losses: Losses,
    pub(super) terms: usize,
    pub(super) bones: Option<Bones>,
    pub(super) dy: Tensor,
}

/// The parameter gradients `layer` writes, from its input `xt` and its output's gradient `dy`,
/// where it trains.
fn parameter_gradients(
    gpu: &Gpu,
    own: &ParamStore,
    layer: &Layer,
    xt: &Tensor,
    dy: &Tensor,
    written: &mut Written,
    d: &mut Vec<Dispatch>,
) -> Result<()> {
    match layer {
        Layer::Conv { conv, weight, bias, store: Store::Own } => {
            let gw = own.view(Part::Grad, weight)?;
            d.extend(conv1d::backward_weight(gpu, *conv, xt, dy, gw, written.again(weight))?);
            let gb = own.view(Part::Grad, bias)?;
            d.push(conv1d::backward_bias(gpu, *conv, dy, gb, written.again(bias))?);
        }
        Layer::TiedConv { conv, weight, store: Store::Own } => {
            // dW[o, i, k] = sum_t x[o, t + pad - k] dy[i, t]: the plain weight gradient with
            // input and output swapped.
            let gw = own.view(Part::Grad, weight)?;
            d.extend(conv1d::backward_weight(gpu, *conv, dy, xt, gw, written.again(weight))?);
        }
        Layer::Bias { name, scale, store: Store::Own, .. } => {
            let gb = own.view(Part::Grad, name)?;
            d.push(bias::backward(gpu, dy, *scale, gb, written.again(name))?);
        }
        _ => {}
    }
    Ok(())
}

/// The parameter gradients written so far: a tied weight's second layer adds to the first's.
#[derive(Default)]
pub(super) struct Written(Vec<String>);

impl Written {
    /// Whether `name`'s gradient was written before (so this layer adds to it); notes it.
    fn again(&mut self, name: &str) -> bool {
        let seen = self.0.iter().any(|n| n == name);
        if !seen {
            self.0.push(name.to_string());
        }
        seen
    }
}
