//! One training step of the autoencoder: forward, loss, backward and Adam recorded into one command
//! encoder and submitted once. Activations are allocated when the step is built and reused; nothing
//! is read back but the loss, and only when asked.
//!
//! Loss (spec §1.6): `mean((Φ†(Φ(x)) - x)^2) + 0.001 mean|W_enc| + 0.00125 mean|W_dec|`, the
//! original's `0.01 mean|W|` per layer averaged over its nested layer lists (5 then 2 in the
//! encoder, 4 then 2 in the decoder).

use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::adam::{self, Adam};
use manifold_core::ops::conv1d;
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::{dropout, l1, maxpool, mse};
use manifold_core::{Dispatch, Error, Gpu, Indices, Part, Result, Seed, Shape, Tensor};

use crate::autoencoder::{Autoencoder, DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};

/// Layer-list nesting that divides each layer's L1 term in the original (spec §1.6).
pub const ENCODER_L1_LAYERS: f32 = 10.0;
pub const DECODER_L1_LAYERS: f32 = 8.0;

/// The seeds of step `t`: input dropout, depool, hidden dropout.
pub fn step_seeds(seed: Seed, t: u64) -> [Seed; 3] {
    let step = seed.derive(t);
    [step.derive(0), step.derive(1), step.derive(2)]
}

/// Loss slots: reconstruction, encoder L1, decoder L1.
pub const LOSS_TERMS: usize = 3;

/// A reusable training step for one batch shape.
pub struct TrainStep {
    input: Tensor,
    losses: Losses,
    dispatches: Vec<Dispatch>,
    /// Indices into `dispatches` whose params change every step.
    input_dropout: usize,
    depool_forward: usize,
    depool_backward: usize,
    hidden_dropout_forward: usize,
    hidden_dropout_backward: usize,
    adam_index: usize,
    adam: Adam,
    rate: f32,
    seed: Seed,
    step: u64,
    param_len: usize,
    /// Elements of the (batch, hidden, frames) tensors the depool and hidden dropout cover.
    wide_len: usize,
    // Other activations stay alive through the dispatches' bind groups.
    output: Tensor,
}

impl TrainStep {
    /// Builds every dispatch for batches of `shape` `(batch, channels, frames)`, frames even.
    pub fn new(gpu: &Gpu, model: &Autoencoder, shape: Shape, adam: Adam, seed: Seed) -> Result<Self> {
        let cfg = model.config;
        let store = &model.store;
        let wide = shape.with_channels(cfg.hidden);
        let hidden = wide.with_frames(shape.frames / 2);
        let tensor = |s: Shape| Tensor::zeros(gpu, s);
        let input = tensor(shape)?;
        let (dropped, z, a) = (tensor(shape)?, tensor(wide)?, tensor(wide)?);
        let h = tensor(hidden)?;
        let argmax = Indices::zeros(gpu, hidden.len())?;
        let (u, ud, y) = (tensor(wide)?, tensor(wide)?, tensor(shape)?);
        let (dy, dud, du, dh, da, dz) =
            (tensor(shape)?, tensor(wide)?, tensor(wide)?, tensor(hidden)?, tensor(wide)?, tensor(wide)?);
        let losses = Losses::new(gpu, LOSS_TERMS)?;
        let value = |name| store.view(Part::Value, name);
        let grad = |name| store.view(Part::Grad, name);
        let [s_in, s_pool, s_hid] = step_seeds(seed, 1);
        let rate = cfg.dropout;
        let enc_scale = l1::weight_scale(cfg.l1, ENCODER_L1_LAYERS, model.encoder.weight_len());
        let dec_scale = l1::weight_scale(cfg.l1, DECODER_L1_LAYERS, model.decoder.weight_len());

        let mut d = Vec::new();
        // Forward.
        let input_dropout = d.len();
        d.push(dropout::forward(gpu, rate, s_in, &input, &dropped)?);
        d.extend(conv1d::forward(gpu, model.encoder, &dropped, value(ENCODER_WEIGHT)?, value(ENCODER_BIAS)?, &z)?);
        d.push(activation::forward(gpu, Activation::Relu, &z, &a)?);
        d.push(maxpool::forward(gpu, &a, &h, &argmax)?);
        let depool_forward = d.len();
        d.push(depool::forward(gpu, Depool::Random(s_pool), &h, &u)?);
        let hidden_dropout_forward = d.len();
        d.push(dropout::forward(gpu, rate, s_hid, &u, &ud)?);
        d.extend(conv1d::forward(gpu, model.decoder, &ud, value(DECODER_WEIGHT)?, value(DECODER_BIAS)?, &y)?);
        // Loss terms.
        d.extend(mse::forward(gpu, &y, &input, 1.0, &losses, 0)?);
        d.extend(l1::forward(gpu, value(ENCODER_WEIGHT)?, enc_scale, &losses, 1)?);
        d.extend(l1::forward(gpu, value(DECODER_WEIGHT)?, dec_scale, &losses, 2)?);
        // Backward.
        d.push(mse::backward(gpu, &y, &input, 1.0, &dy)?);
        d.extend(conv1d::backward_weight(gpu, model.decoder, &ud, &dy, grad(DECODER_WEIGHT)?, false)?);
        d.push(conv1d::backward_bias(gpu, model.decoder, &dy, grad(DECODER_BIAS)?, false)?);
        d.extend(conv1d::backward_input(gpu, model.decoder, &dy, value(DECODER_WEIGHT)?, &dud)?);
        let hidden_dropout_backward = d.len();
        d.push(dropout::backward(gpu, rate, s_hid, &dud, &du)?);
        let depool_backward = d.len();
        d.push(depool::backward(gpu, Depool::Random(s_pool), &du, &dh)?);
        d.push(maxpool::backward(gpu, &dh, &argmax, &da)?);
        d.push(activation::backward(gpu, Activation::Relu, &z, &da, &dz)?);
        d.extend(conv1d::backward_weight(gpu, model.encoder, &dropped, &dz, grad(ENCODER_WEIGHT)?, false)?);
        d.push(conv1d::backward_bias(gpu, model.encoder, &dz, grad(ENCODER_BIAS)?, false)?);
        d.push(l1::backward(gpu, value(ENCODER_WEIGHT)?, enc_scale, grad(ENCODER_WEIGHT)?)?);
        d.push(l1::backward(gpu, value(DECODER_WEIGHT)?, dec_scale, grad(DECODER_WEIGHT)?)?);
        // Update.
        let adam_index = d.len();
        d.push(adam::step(gpu, adam, store, 1)?);

        Ok(TrainStep {
            input,
            losses,
            dispatches: d,
            input_dropout,
            depool_forward,
            depool_backward,
            hidden_dropout_forward,
            hidden_dropout_backward,
            adam_index,
            adam,
            rate,
            seed,
            step: 0,
            param_len: store.len(),
            wide_len: wide.len(),
            output: y,
        })
    }

    /// The batch the next step trains on; upload into it between steps.
    pub fn input(&self) -> &Tensor {
        &self.input
    }

    /// The last step's reconstruction (with training-time dropout and depool).
    pub fn output(&self) -> &Tensor {
        &self.output
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Continues counting from `steps` (resuming a checkpoint): the next step is `steps + 1`, with
    /// that step's masks and Adam bias correction.
    pub fn set_steps(&mut self, steps: u64) {
        self.step = steps;
    }

    /// The number of dispatches one step records.
    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    /// Sets the per-step params of step `t`: seeds and Adam's bias correction.
    fn prepare(&self, gpu: &Gpu, t: u64) {
        let [s_in, s_pool, s_hid] = step_seeds(self.seed, t);
        let d = &self.dispatches;
        d[self.input_dropout].set_params(gpu, &dropout::Params::new(self.input.len(), self.rate, s_in));
        let pool = depool::Params::new(self.wide_len / 2, Depool::Random(s_pool));
        d[self.depool_forward].set_params(gpu, &pool);
        d[self.depool_backward].set_params(gpu, &pool);
        let hid = dropout::Params::new(self.wide_len, self.rate, s_hid);
        d[self.hidden_dropout_forward].set_params(gpu, &hid);
        d[self.hidden_dropout_backward].set_params(gpu, &hid);
        d[self.adam_index].set_params(gpu, &self.adam.params(self.param_len, t));
    }

    /// One step: records every dispatch into one encoder, submits once. With `read_loss` it waits
    /// and returns the loss terms [reconstruction, encoder L1, decoder L1]; a non-finite total is
    /// [`Error::NonFiniteLoss`].
    pub fn step(&mut self, gpu: &Gpu, read_loss: bool) -> Result<Option<[f32; LOSS_TERMS]>> {
        self.step += 1;
        self.prepare(gpu, self.step);
        let all: Vec<&Dispatch> = self.dispatches.iter().collect();
        gpu.submit(all)?;
        if !read_loss {
            return Ok(None);
        }
        let values = self.losses.read(gpu)?;
        let terms = [values[0], values[1], values[2]];
        let total: f32 = terms.iter().sum();
        if !total.is_finite() {
            return Err(Error::NonFiniteLoss { step: self.step, value: total });
        }
        Ok(Some(terms))
    }
}
