//! Networks as lists of layers. Every model here (the 2016 and 2015 autoencoders, the trajectory
//! network Υ, the foot-contact network Γ) is a [`Layer`] list whose parameters live in named
//! slots of a [`ParamStore`]; this module runs a list at inference and records one training step of
//! it (forward, loss, backward, Adam) into a fixed set of dispatches.
//!
//! A layer's parameters are either the model's own ([`Store::Own`], trained) or a frozen model's
//! ([`Store::Frozen`]: the CAE decoder under Υ). Tied layers name the same weight as the layer they
//! mirror, and their gradients add up.

use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::adam::{self, Adam};
use manifold_core::ops::bone_length::{self, Bone, Bones, Target};
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::dropout::Dropout;
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{bias, dropout, l1, maxpool, mse};
use manifold_core::{Dispatch, Error, Gpu, Indices, ParamStore, Part, Result, Seed, Shape, Tensor, View};

/// Which store a layer's parameters are in.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Store {
    Own,
    Frozen,
}

#[derive(Clone, PartialEq, Debug)]
pub enum Layer {
    /// Inverted dropout in training, identity at inference.
    Dropout(Dropout),
    /// `y = conv(x, W) + b`.
    Conv {
        conv: Conv1d,
        weight: String,
        bias: String,
        store: Store,
    },
    /// `y = conv(x, W~)` with `W~` the time-reversed transpose of `conv`'s weight: maps
    /// `conv.c_out` channels back to `conv.c_in`, as a tied decoder does.
    TiedConv {
        conv: Conv1d,
        weight: String,
        store: Store,
    },
    /// `x += scale * b` per channel, in place.
    Bias {
        name: String,
        channels: usize,
        scale: f32,
        store: Store,
    },
    Act(Activation),
    /// Max over pairs of frames.
    Pool,
    /// Random one-slot depool in training, `x/2` spread at inference.
    Depool,
    /// `x/2` into both frames in training and at inference alike (the 2015 inverse pooling).
    Spread,
}

impl Layer {
    pub fn conv(conv: Conv1d, prefix: &str, store: Store) -> Layer {
        Layer::Conv { conv, weight: format!("{prefix}.weight"), bias: format!("{prefix}.bias"), store }
    }

    /// The output shape for an input of `s`.
    pub fn output(&self, s: Shape) -> Shape {
        match self {
            Layer::Conv { conv, .. } => s.with_channels(conv.c_out),
            Layer::TiedConv { conv, .. } => s.with_channels(conv.c_in),
            Layer::Pool => s.with_frames(s.frames / 2),
            Layer::Depool | Layer::Spread => s.with_frames(s.frames * 2),
            Layer::Dropout(_) | Layer::Bias { .. } | Layer::Act(_) => s,
        }
    }

    /// The parameters this layer declares in its own store, as (name, shape). Tied convolutions
    /// declare nothing: they reuse their encoder's weight.
    fn declares(&self) -> Vec<(String, Vec<usize>)> {
        match self {
            Layer::Conv { conv, weight, bias, store: Store::Own } => {
                vec![(weight.clone(), vec![conv.c_out, conv.c_in, conv.width]), (bias.clone(), vec![conv.c_out])]
            }
            Layer::Bias { name, channels, store: Store::Own, .. } => vec![(name.clone(), vec![*channels])],
            _ => Vec::new(),
        }
    }

    fn trains(&self) -> bool {
        matches!(
            self,
            Layer::Conv { store: Store::Own, .. }
                | Layer::TiedConv { store: Store::Own, .. }
                | Layer::Bias { store: Store::Own, .. }
        )
    }

    fn random(&self) -> bool {
        matches!(self, Layer::Dropout(_) | Layer::Depool)
    }
}

/// Every parameter the layers declare, in order, each once.
pub fn parameters(layers: &[Layer]) -> Vec<(String, Vec<usize>)> {
    let mut all: Vec<(String, Vec<usize>)> = Vec::new();
    for (name, shape) in layers.iter().flat_map(Layer::declares) {
        if !all.iter().any(|(n, _)| *n == name) {
            all.push((name, shape));
        }
    }
    all
}

/// A store laid out for `layers`' parameters, all zero.
pub fn store_for(gpu: &Gpu, layers: &[Layer]) -> Result<ParamStore> {
    let params = parameters(layers);
    let layout: Vec<(&str, usize)> = params.iter().map(|(n, s)| (n.as_str(), s.iter().product())).collect();
    ParamStore::new(gpu, &layout)
}

/// The stores a layer list reads its parameters from.
#[derive(Clone, Copy)]
pub struct Stores<'a> {
    pub own: &'a ParamStore,
    pub frozen: Option<&'a ParamStore>,
}

impl<'a> Stores<'a> {
    pub fn own(own: &'a ParamStore) -> Self {
        Stores { own, frozen: None }
    }

    fn get(&self, store: Store) -> Result<&'a ParamStore> {
        match store {
            Store::Own => Ok(self.own),
            Store::Frozen => self.frozen.ok_or_else(|| Error::UnknownParameter("a frozen model's store".into())),
        }
    }

    fn view(&self, store: Store, part: Part, name: &str) -> Result<View<'a>> {
        self.get(store)?.view(part, name)
    }
}

/// Runs `layers` at inference on `x`: dropout off, spread depool. One submit.
pub fn infer(gpu: &Gpu, layers: &[Layer], stores: Stores<'_>, x: &Tensor) -> Result<Tensor> {
    let mut dispatches = Vec::new();
    let mut keep = Vec::new();
    let mut current: Option<Tensor> = None;
    for layer in layers {
        let input = current.as_ref().unwrap_or(x);
        let shape = layer.output(input.shape());
        let fresh = || Tensor::zeros(gpu, shape);
        let output = match layer {
            Layer::Dropout(_) => continue,
            Layer::Conv { conv, weight, bias, store } => {
                let y = fresh()?;
                let (w, b) = (stores.view(*store, Part::Value, weight)?, stores.view(*store, Part::Value, bias)?);
                dispatches.extend(conv1d::forward(gpu, *conv, input, w, b, &y)?);
                y
            }
            Layer::TiedConv { conv, weight, store } => {
                let y = fresh()?;
                let w = stores.view(*store, Part::Value, weight)?;
                dispatches.extend(conv1d::backward_input(gpu, *conv, input, w, &y)?);
                y
            }
            Layer::Bias { name, scale, store, .. } => {
                // In place on a tensor of our own; the caller's input is never written.
                let y = match current.take() {
                    Some(t) => t,
                    None => copy(gpu, x, &mut dispatches)?,
                };
                dispatches.push(bias::forward(gpu, &y, stores.view(*store, Part::Value, name)?, *scale)?);
                y
            }
            Layer::Act(kind) => {
                let y = fresh()?;
                dispatches.push(activation::forward(gpu, *kind, input, &y)?);
                y
            }
            Layer::Pool => {
                let y = fresh()?;
                let argmax = Indices::zeros(gpu, shape.len())?;
                dispatches.push(maxpool::forward(gpu, input, &y, &argmax)?);
                keep.push(argmax);
                y
            }
            Layer::Depool | Layer::Spread => {
                let y = fresh()?;
                dispatches.push(depool::forward(gpu, Depool::Spread, input, &y)?);
                y
            }
        };
        current = Some(output);
    }
    match current {
        Some(y) => {
            gpu.run(&dispatches)?;
            Ok(y)
        }
        None => {
            let y = copy(gpu, x, &mut dispatches)?;
            gpu.run(&dispatches)?;
            Ok(y)
        }
    }
}

/// A copy of `x` (dropout at rate 0 is the identity).
fn copy(gpu: &Gpu, x: &Tensor, dispatches: &mut Vec<Dispatch>) -> Result<Tensor> {
    let y = Tensor::zeros(gpu, x.shape())?;
    dispatches.push(dropout::forward(gpu, &Dropout::new(0.0), Seed(0), x, &y)?);
    Ok(y)
}

/// What a training step minimises, besides the mean squared error against its target.
#[derive(Clone, PartialEq, Debug, Default)]
pub struct Objective {
    /// `scale * sum|W|` per named own weight (the original's `0.01 mean|W|` over nested layer
    /// lists; see [`l1::weight_scale`]).
    pub weight_l1: Vec<(String, f32)>,
    /// `scale * sum|h|` on the output of layer `index` (the 2015 hidden-unit sparsity).
    pub activation_l1: Option<(usize, f32)>,
    /// Each bone of the output as long as the same bone of the target at the same frame.
    pub bone_lengths: Option<BoneTerm>,
}

/// `weight · mean_{n, b, t} (|p_child − p_parent| − |q_child − q_parent|)²` between the output p
/// and the target q, both read as positions through `p = x · gain + offset` per channel: the body of
/// the target kept, whatever body it is in (the training set's bone-length augmentation included).
#[derive(Clone, PartialEq, Debug)]
pub struct BoneTerm {
    pub bones: Vec<Bone>,
    pub gain: Vec<f32>,
    pub offset: Vec<f32>,
    pub weight: f32,
}

impl Objective {
    /// The original's weight penalty `gamma * mean|W| / nesting` on every own kernel of `layers`
    /// (spec §1.6), and nothing else.
    pub fn weight_penalty(layers: &[Layer], gamma: f32, nesting: f32) -> Objective {
        let weight_l1 = parameters(layers)
            .into_iter()
            .filter(|(_, shape)| shape.len() == 3)
            .map(|(name, shape)| (name, l1::weight_scale(gamma, nesting, shape.iter().product())))
            .collect();
        Objective { weight_l1, ..Objective::default() }
    }
}

/// The seeds of step `t`'s random layers, in layer order (dropouts and depools alike).
pub fn step_seed(seed: Seed, t: u64, k: usize) -> Seed {
    seed.derive(t).derive(k as u64)
}

enum Random {
    Dropout { shape: Shape, dropout: Dropout, k: usize },
    Depool { pairs: usize, k: usize },
}

/// What one training step runs: the layers, where their parameters are, what it minimises, and
/// whether it trains towards a separate target of `target` channels (upload it into
/// [`TrainGraph::target`]) or, without one, towards its own input, as an autoencoder does.
#[derive(Clone, Copy)]
pub struct Task<'a> {
    pub layers: &'a [Layer],
    pub stores: Stores<'a>,
    pub target: Option<usize>,
    pub objective: &'a Objective,
}

/// A reusable training step of one layer list for one batch shape: every dispatch built once,
/// recorded into one encoder and submitted once per step.
pub struct TrainGraph {
    input: Tensor,
    target: Option<Tensor>,
    output: Tensor,
    losses: Losses,
    dispatches: Vec<Dispatch>,
    /// Dispatches whose params change every step, with what they need.
    randoms: Vec<(usize, Random)>,
    adam_index: usize,
    adam: Adam,
    seed: Seed,
    step: u64,
    param_len: usize,
    terms: usize,
    // Activations, switches and bones stay alive through the dispatches' bind groups.
    _keep: (Vec<Tensor>, Vec<Indices>, Option<Bones>),
}

impl TrainGraph {
    /// Builds the step of `task` for inputs of `shape`.
    pub fn new(gpu: &Gpu, task: Task<'_>, shape: Shape, adam: Adam, seed: Seed) -> Result<Self> {
        let Task { layers, stores, target: target_channels, objective } = task;
        let tensor = |s: Shape| Tensor::zeros(gpu, s);
        let own = stores.own;
        // Forward: `values[at[i]]` is layer i's input; a bias works in place, so shares it.
        let mut values = vec![tensor(shape)?];
        let mut at = vec![0usize];
        let mut switches: Vec<Option<usize>> = Vec::new();
        let mut argmaxes = Vec::new();
        let mut d = Vec::new();
        let mut randoms = Vec::new();
        let mut k = 0;
        for layer in layers {
            let x = at[at.len() - 1];
            let out_shape = layer.output(values[x].shape());
            let y = if matches!(layer, Layer::Bias { .. }) {
                x
            } else {
                values.push(tensor(out_shape)?);
                values.len() - 1
            };
            let (xt, yt) = (&values[x], &values[y]);
            let mut switch = None;
            match layer {
                Layer::Dropout(layer) => {
                    randoms.push((d.len(), Random::Dropout { shape: xt.shape(), dropout: layer.clone(), k }));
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
                    argmaxes.push(Indices::zeros(gpu, out_shape.len())?);
                    switch = Some(argmaxes.len() - 1);
                    d.push(maxpool::forward(gpu, xt, yt, &argmaxes[argmaxes.len() - 1])?);
                }
                Layer::Depool => {
                    randoms.push((d.len(), Random::Depool { pairs: xt.len(), k }));
                    d.push(depool::forward(gpu, Depool::Random(step_seed(seed, 1, k)), xt, yt)?);
                }
                Layer::Spread => d.push(depool::forward(gpu, Depool::Spread, xt, yt)?),
            }
            switches.push(switch);
            if layer.random() {
                k += 1;
            }
            at.push(y);
        }
        let out = at[layers.len()];
        let out_shape = values[out].shape();
        let target = match target_channels {
            Some(c) => Some(tensor(shape.with_frames(out_shape.frames).with_channels(c))?),
            None => None,
        };
        let target_view = target.as_ref().unwrap_or(&values[0]);
        if target_view.shape() != out_shape {
            let (expected, got) = (format!("{out_shape:?}"), format!("{:?}", target_view.shape()));
            return Err(Error::Shape { op: "training target", expected, got });
        }

        // Loss terms: reconstruction, then each weight penalty, the activation penalty, the bones.
        let terms = 1
            + objective.weight_l1.len()
            + usize::from(objective.activation_l1.is_some())
            + usize::from(objective.bone_lengths.is_some());
        let losses = Losses::new(gpu, terms)?;
        d.extend(mse::forward(gpu, &values[out], target_view, 1.0, &losses, 0)?);
        for (slot, (name, scale)) in objective.weight_l1.iter().enumerate() {
            d.extend(l1::forward(gpu, own.view(Part::Value, name)?, *scale, &losses, 1 + slot)?);
        }
        if let Some((index, scale)) = objective.activation_l1 {
            let h = &values[at[index + 1]];
            let slot = 1 + objective.weight_l1.len();
            d.extend(l1::forward(gpu, h.view(), scale, &losses, slot)?);
        }
        let bones = match &objective.bone_lengths {
            Some(term) => Some((Bones::mapped(gpu, &term.bones, &term.gain, &term.offset)?, term.weight)),
            None => None,
        };
        if let Some((bones, weight)) = &bones {
            let target = Target::Matching(target_view);
            d.extend(bone_length::forward_to(gpu, bones, &values[out], target, *weight, &losses, terms - 1)?);
        }

        // Backward. `grads[at[i]]` is the gradient of layer i's input, once computed.
        let mut grads: Vec<Option<Tensor>> = (0..values.len()).map(|_| None).collect();
        let dy = tensor(out_shape)?;
        d.push(mse::backward(gpu, &values[out], target_view, 1.0, &dy)?);
        if let Some((bones, weight)) = &bones {
            let target = Target::Matching(target_view);
            d.push(bone_length::backward_to(gpu, bones, &values[out], target, *weight, &dy)?);
        }
        grads[out] = Some(dy);
        // A gradient is overwritten by the first layer that writes it and added to by the rest.
        let mut written: Vec<String> = Vec::new();
        let mut accumulate = |name: &str| {
            let seen = written.iter().any(|n| n == name);
            if !seen {
                written.push(name.to_string());
            }
            seen
        };
        let mut kept = Vec::new();
        let zero_bias: Vec<Tensor> = layers
            .iter()
            .filter_map(|l| match l {
                Layer::TiedConv { conv, .. } => Some(tensor(Shape::new(1, conv.c_out, 1))),
                _ => None,
            })
            .collect::<Result<_>>()?;
        let mut tied = zero_bias.len();
        for (i, layer) in layers.iter().enumerate().rev() {
            if layer.random() {
                k -= 1;
            }
            if let Some((index, scale)) = objective.activation_l1
                && index == i
            {
                let g = grads[at[i + 1]].as_ref().expect("gradient of a later layer");
                d.push(l1::backward(gpu, values[at[i + 1]].view(), scale, g.view())?);
            }
            let (x, y) = (at[i], at[i + 1]);
            let dy = grads[y].take().expect("gradient of a later layer");
            let xt = &values[x];
            // Parameter gradients.
            match layer {
                Layer::Conv { conv, weight, bias, store: Store::Own } => {
                    let gw = own.view(Part::Grad, weight)?;
                    d.extend(conv1d::backward_weight(gpu, *conv, xt, &dy, gw, accumulate(weight))?);
                    let gb = own.view(Part::Grad, bias)?;
                    d.push(conv1d::backward_bias(gpu, *conv, &dy, gb, accumulate(bias))?);
                }
                Layer::TiedConv { conv, weight, store: Store::Own } => {
                    // dW[o, i, k] = sum_t x[o, t + pad - k] dy[i, t]: the plain weight gradient with
                    // input and output swapped.
                    let gw = own.view(Part::Grad, weight)?;
                    d.extend(conv1d::backward_weight(gpu, *conv, &dy, xt, gw, accumulate(weight))?);
                }
                Layer::Bias { name, scale, store: Store::Own, .. } => {
                    let gb = own.view(Part::Grad, name)?;
                    d.push(bias::backward(gpu, &dy, *scale, gb, accumulate(name))?);
                }
                _ => {}
            }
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
            let dx = tensor(xt.shape())?;
            match layer {
                Layer::Dropout(layer) => {
                    randoms.push((d.len(), Random::Dropout { shape: xt.shape(), dropout: layer.clone(), k }));
                    d.push(dropout::backward(gpu, layer, step_seed(seed, 1, k), &dy, &dx)?);
                }
                Layer::Conv { conv, weight, store, .. } => {
                    let w = stores.view(*store, Part::Value, weight)?;
                    d.extend(conv1d::backward_input(gpu, *conv, &dy, w, &dx)?);
                }
                Layer::TiedConv { conv, weight, store } => {
                    let w = stores.view(*store, Part::Value, weight)?;
                    d.extend(conv1d::forward(gpu, *conv, &dy, w, zero_bias[tied].view(), &dx)?);
                }
                Layer::Act(kind) => d.push(activation::backward(gpu, *kind, xt, &dy, &dx)?),
                Layer::Pool => {
                    let argmax = &argmaxes[switches[i].expect("a pool's switches")];
                    d.push(maxpool::backward(gpu, &dy, argmax, &dx)?);
                }
                Layer::Depool => {
                    randoms.push((d.len(), Random::Depool { pairs: dx.len(), k }));
                    d.push(depool::backward(gpu, Depool::Random(step_seed(seed, 1, k)), &dy, &dx)?);
                }
                Layer::Spread => d.push(depool::backward(gpu, Depool::Spread, &dy, &dx)?),
                Layer::Bias { .. } => unreachable!("handled above"),
            }
            kept.push(dy);
            grads[x] = Some(dx);
        }
        for (name, scale) in &objective.weight_l1 {
            d.push(l1::backward(gpu, own.view(Part::Value, name)?, *scale, own.view(Part::Grad, name)?)?);
        }
        let adam_index = d.len();
        d.push(adam::step(gpu, adam, own, 1)?);
        let output = values.swap_remove(out);
        let input = values.swap_remove(0);
        values.extend(kept);
        values.extend(zero_bias);
        Ok(TrainGraph {
            input,
            target,
            output,
            losses,
            dispatches: d,
            randoms,
            adam_index,
            adam,
            seed,
            step: 0,
            param_len: own.len(),
            terms,
            _keep: (values, argmaxes, bones.map(|(b, _)| b)),
        })
    }

    /// The batch the next step trains on; upload into it between steps.
    pub fn input(&self) -> &Tensor {
        &self.input
    }

    /// The separate target, when the step has one.
    pub fn target(&self) -> Option<&Tensor> {
        self.target.as_ref()
    }

    /// The last step's output (with training-time dropout and depool).
    pub fn output(&self) -> &Tensor {
        &self.output
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Continues counting from `steps`: the next step is `steps + 1`, with that step's masks and
    /// Adam bias correction.
    pub fn set_steps(&mut self, steps: u64) {
        self.step = steps;
    }

    /// Adam's learning rate from the next step on.
    pub fn set_lr(&mut self, lr: f32) {
        self.adam.lr = lr;
    }

    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    /// Loss terms: reconstruction, each weight penalty, the activation penalty, the bones.
    pub fn terms(&self) -> usize {
        self.terms
    }

    fn prepare(&self, gpu: &Gpu, t: u64) {
        for (index, random) in &self.randoms {
            let dispatch = &self.dispatches[*index];
            match random {
                Random::Dropout { shape, dropout, k } => {
                    dispatch.set_params(gpu, &dropout::Params::new(*shape, dropout, step_seed(self.seed, t, *k)))
                }
                &Random::Depool { pairs, k } => {
                    let mode = Depool::Random(step_seed(self.seed, t, k));
                    dispatch.set_params(gpu, &depool::Params::new(pairs, mode))
                }
            }
        }
        self.dispatches[self.adam_index].set_params(gpu, &self.adam.params(self.param_len, t));
    }

    /// One step: every dispatch in one encoder, one submit. With `read_loss` it waits and returns
    /// the loss terms; a non-finite total is [`Error::NonFiniteLoss`].
    pub fn step(&mut self, gpu: &Gpu, read_loss: bool) -> Result<Option<Vec<f32>>> {
        self.step += 1;
        self.prepare(gpu, self.step);
        gpu.submit(&self.dispatches)?;
        if !read_loss {
            return Ok(None);
        }
        let terms = self.losses.read(gpu)?;
        let total: f32 = terms.iter().sum();
        if !total.is_finite() {
            return Err(Error::NonFiniteLoss { step: self.step, value: total });
        }
        Ok(Some(terms))
    }
}
