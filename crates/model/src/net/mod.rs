//! Networks as lists of layers. Every model here (the 2016 and 2015 autoencoders, the trajectory
//! network Υ, the foot-contact network Γ) is a [`Layer`] list whose parameters live in named
//! slots of a [`ParamStore`]; this module runs a list at inference and records one training step of
//! it (forward, loss, backward, Adam) into a fixed set of dispatches.
//!
//! A layer's parameters are either the model's own ([`Store::Own`], trained) or a frozen model's
//! ([`Store::Frozen`]: the CAE decoder under Υ). Tied layers name the same weight as the layer they
//! mirror, and their gradients add up.

mod step;

pub use step::TrainGraph;

use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::bone_length::Bone;
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::dropout::Dropout;
use manifold_core::ops::{bias, dropout, l1, maxpool};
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
    // No layer but dropout: the identity, as a copy.
    let y = match current {
        Some(y) => y,
        None => copy(gpu, x, &mut dispatches)?,
    };
    gpu.run(&dispatches)?;
    Ok(y)
}

/// A copy of `x` (dropout at rate 0 is the identity).
fn copy(gpu: &Gpu, x: &Tensor, dispatches: &mut Vec<Dispatch>) -> Result<Tensor> {
    let y = Tensor::zeros(gpu, x.shape())?;
    dispatches.push(copy_into(gpu, x, &y)?);
    Ok(y)
}

/// A dispatch that copies `x` into `y`, every time it runs.
fn copy_into(gpu: &Gpu, x: &Tensor, y: &Tensor) -> Result<Dispatch> {
    dropout::forward(gpu, &Dropout::new(0.0), Seed(0), x, y)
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
    /// Taken on a second pass of the batch as [`infer`] runs it (no dropout, the spread depool),
    /// the reconstruction `eval` measures, instead of on the training pass's output, whose bones
    /// vary with the masks and the random depool; its gradient adds to the training pass's.
    pub clean: bool,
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
