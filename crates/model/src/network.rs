//! What a kind of network is, in one place: the [`Network`] trait. Each network implements it in
//! its own file (the autoencoders in `autoencoder.rs`, Υ in `regressor.rs`, Γ in
//! `footstepper.rs`), and everything that trains, saves or loads a network goes through it: the
//! [`crate::trainer::Trainer`] is generic over it, and a checkpoint is turned back into a network by
//! [`Network::from_checkpoint`], which checks the checkpoint's architecture first. Adding a network
//! is one file with one `impl Network`, and a line in `train`'s list of subcommands.

use std::ops::Range;
use std::path::Path;

use manifold_core::{Gpu, ParamStore, Part, Seed, Shape};
use manifold_motion::dataset::Dataset;

use crate::checkpoint::{Checkpoint, CheckpointError, Moments, Named};
use crate::error::Error;
use crate::net::{self, Layer, Objective, Stores};

/// What a network is trained to output, for each window.
pub enum Targets {
    /// The normalised window itself, every channel: an autoencoder's input, Υ's target.
    Window,
    /// Targets of the network's own, `channels` per frame, for the training windows then the
    /// validation windows, each in dataset order.
    Own { channels: usize, train: Vec<f32>, validation: Vec<f32> },
}

pub trait Network: Sized {
    /// What a fresh network is made from besides its seed.
    type Config;
    /// The architecture names its checkpoints record; [`Network::from_checkpoint`] takes these only.
    const ARCHS: &'static [&'static str];
    /// What it is, for messages: "an autoencoder", "a trajectory network".
    const WHAT: &'static str;
    /// The command that trains one, for messages that say where a checkpoint of it comes from.
    const TRAINED_BY: &'static str;

    /// A fresh network, initialised from `seed`.
    fn fresh(gpu: &Gpu, config: Self::Config, seed: Seed) -> Result<Self, Error>;

    /// The network in `checkpoint`, whose architecture is one of [`Network::ARCHS`]; its sizes come
    /// from the checkpoint's own shapes.
    fn restore(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> Result<Self, Error>;

    /// The architecture name its checkpoints record: one of [`Network::ARCHS`].
    fn arch(&self) -> &'static str;

    /// The loss curve's title.
    fn title(&self) -> String;

    /// Adam's rate at batch 16 when the user gives none: 1e-3 (Adam's own default, and the
    /// original's for this optimiser) trains the ReLU networks in a few epochs where the original's
    /// 1e-5 at batch 1 took 100.
    fn default_lr(&self) -> f32 {
        1e-3
    }

    /// The training path, which is also the inference path with dropout off.
    fn layers(&self) -> Vec<Layer>;

    /// The parameters being trained.
    fn store(&self) -> &ParamStore;

    /// The stores the layers read: the trained one, and a frozen one if the network drives another.
    fn stores(&self) -> Stores<'_> {
        Stores::own(self.store())
    }

    /// The loss beside the data term, for batches of `shape`.
    fn objective(&self, shape: Shape) -> Objective;

    /// The feature channels the network reads.
    fn inputs(&self) -> Range<usize>;

    /// Window lengths must be a multiple of this (one halving per pooling layer).
    fn frame_multiple(&self) -> usize {
        1
    }

    /// What it is trained to output on `data`. A network whose targets are normalised by
    /// statistics of their own computes them here unless it is `resumed`, which keeps its
    /// checkpoint's.
    fn targets(&mut self, _data: &Dataset, _resumed: bool) -> Targets {
        Targets::Window
    }

    /// Metadata its checkpoints carry beside the trainer's, which [`Network::restore`] reads back.
    fn metadata(&self) -> Vec<(String, String)> {
        Vec::new()
    }

    /// Parameters its checkpoints carry that are not trained (a frozen network it drives).
    fn frozen_parameters(&self, _gpu: &Gpu) -> Result<Vec<Named>, Error> {
        Ok(Vec::new())
    }

    /// The network in `checkpoint`, after checking that the checkpoint is of this kind: a checkpoint
    /// of another network is an error naming the file, what it holds and the command that makes
    /// the one asked for.
    fn from_checkpoint(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> Result<Self, Error> {
        if !Self::ARCHS.contains(&checkpoint.arch.as_str()) {
            let problem = format!(
                "holds a `{}` network, not {} ({}; from `{}`)",
                checkpoint.arch,
                Self::WHAT,
                Self::ARCHS.join(", "),
                Self::TRAINED_BY
            );
            return Err(CheckpointError { path: path.into(), problem }.into());
        }
        Self::restore(gpu, checkpoint, path)
    }

    /// Reads the checkpoint at `path` and the network in it.
    fn read(gpu: &Gpu, path: &Path) -> Result<(Self, Checkpoint), Error> {
        let checkpoint = Checkpoint::read(path)?;
        Ok((Self::from_checkpoint(gpu, &checkpoint, path)?, checkpoint))
    }

    /// Every parameter as a checkpoint carries it, with Adam's moments for the trained ones (empty
    /// for the frozen ones).
    fn named(&self, gpu: &Gpu) -> Result<(Vec<Named>, Moments), Error> {
        let store = self.store();
        let (mut params, mut m, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (name, shape) in net::parameters(&self.layers()) {
            params.push(Named { data: store.download(gpu, Part::Value, &name)?, name: name.clone(), shape });
            m.push(store.download(gpu, Part::FirstMoment, &name)?);
            v.push(store.download(gpu, Part::SecondMoment, &name)?);
        }
        for p in self.frozen_parameters(gpu)? {
            params.push(p);
            m.push(Vec::new());
            v.push(Vec::new());
        }
        Ok((params, (m, v)))
    }
}

/// A shape-checked 3-d parameter of a checkpoint, or an error naming it.
pub fn kernel_shape(checkpoint: &Checkpoint, path: &Path, name: &str) -> Result<Vec<usize>, Error> {
    checkpoint
        .param(name)
        .map(|p| p.shape.clone())
        .filter(|s| s.len() == 3)
        .ok_or_else(|| CheckpointError { path: path.into(), problem: format!("no 3-d parameter `{name}`") }.into())
}

/// Uploads every slot of `store` from the checkpoint parameter of the same name.
pub fn load_parameters(gpu: &Gpu, store: &ParamStore, checkpoint: &Checkpoint, path: &Path) -> Result<(), Error> {
    let fail = |problem: String| CheckpointError { path: path.into(), problem };
    for slot in store.slots() {
        let p = checkpoint.param(&slot.name).ok_or_else(|| fail(format!("no parameter `{}`", slot.name)))?;
        if p.data.len() != slot.len {
            return Err(
                fail(format!("`{}` has {} values, the model needs {}", slot.name, p.data.len(), slot.len)).into()
            );
        }
        store.upload(gpu, Part::Value, &slot.name, &p.data)?;
    }
    Ok(())
}
