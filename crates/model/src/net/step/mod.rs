//! One training step of a layer list recorded once: forward, the loss terms, backward and Adam,
//! every dispatch built when the step is and submitted together each time it runs.

use manifold_core::ops::adam::{self, Adam};
use manifold_core::ops::bone_length::Bones;
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::dropout::{self, Dropout};
use manifold_core::ops::reduce::Losses;
use manifold_core::{Dispatch, Error, Gpu, Indices, Result, Seed, Shape, Tensor};

use super::{Task, step_seed};

mod record;

use record::{LossTerms, Recorder, Written};

enum Random {
    Dropout { shape: Shape, dropout: Dropout, k: usize },
    Depool { pairs: usize, k: usize },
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
    // Activations, switches and bones stay alive through the dispatches' bind groups, the clean
    // pass's too.
    _keep: (Vec<Tensor>, Vec<Indices>, Vec<Bones>),
}

impl TrainGraph {
    /// Builds the step of `task` for inputs of `shape`.
    pub fn new(gpu: &Gpu, task: Task<'_>, shape: Shape, adam: Adam, seed: Seed) -> Result<Self> {
        let Task { layers, stores, target: target_channels, objective } = task;
        let mut r = Recorder::new(gpu, stores, seed, shape)?;
        r.forward(layers)?;
        let out = r.at[layers.len()];
        let out_shape = r.values[out].shape();
        let target = match target_channels {
            Some(c) => Some(Tensor::zeros(gpu, shape.with_frames(out_shape.frames).with_channels(c))?),
            None => None,
        };
        let target_shape = target.as_ref().unwrap_or(&r.values[0]).shape();
        if target_shape != out_shape {
            let (expected, got) = (format!("{out_shape:?}"), format!("{target_shape:?}"));
            return Err(Error::Shape { op: "training target", expected, got });
        }
        let clean = objective.bone_lengths.as_ref().filter(|term| term.clean);
        let LossTerms { losses, terms, bones, dy } = r.losses(objective, out, target.as_ref(), clean.is_none())?;
        let mut bones: Vec<Bones> = bones.into_iter().collect();
        let mut written = Written::default();
        let kept = r.backward(layers, objective, out, dy, &mut written)?;
        let mut clean_pass = None;
        if let Some(term) = clean {
            let target = target.as_ref().unwrap_or(&r.values[0]);
            let (mut c, clean_bones) = r.clean_pass(layers, term, target, (&losses, terms - 1), &mut written)?;
            r.dispatches.append(&mut c.dispatches);
            bones.push(clean_bones);
            clean_pass = Some(c);
        }
        let Recorder { mut values, mut argmaxes, dispatches: mut d, randoms, .. } = r;
        let adam_index = d.len();
        d.push(adam::step(gpu, adam, stores.own, 1)?);
        let output = values.swap_remove(out);
        let input = values.swap_remove(0);
        values.extend(kept);
        if let Some(c) = clean_pass {
            values.extend(c.values);
            argmaxes.extend(c.argmaxes);
        }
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
            param_len: stores.own.len(),
            terms,
            _keep: (values, argmaxes, bones),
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
