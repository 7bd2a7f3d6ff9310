//! The trajectory network Υ (Holden, Saito, Komura 2016 §5; spec §1.5): the high-level controller
//! that maps a root trajectory and foot contacts to the CAE's hidden units, decoded by the frozen
//! CAE decoder into full-body motion.
//!
//! ```text
//! Υ:  [Dropout(0.25) → Conv(w) → ReLU] × 3 with 7→64 (w45), 64→128 (w25), 128→256 (w15) → MaxPool(2)
//! ```
//!
//! Its input is the last seven feature channels (root vx, vz, ω and the four contacts), normalised
//! with the CAE's statistics; 716,928 parameters at this shape. It is trained through the CAE's
//! decoder, which stays as it is, and its checkpoints carry that CAE under [`CAE_PREFIX`].

use std::path::Path;

use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::dropout::Dropout;
use manifold_core::{Gpu, ParamStore, Part, Result, Seed, Shape, Tensor};
use manifold_motion::layout;

use crate::autoencoder::Autoencoder;
use crate::checkpoint::{Checkpoint, CheckpointError, Named};
use crate::net::{self, Layer, Objective, Store, Stores};
use crate::network::{self, Network};

/// The feature channels Υ reads: root motion then contacts.
pub const INPUTS: std::ops::Range<usize> = layout::ROOT_MOTION.start..layout::CONTACTS.end;

/// The original's per-layer L1 factor and its nesting: 13 layers in Υ, averaged again with the
/// decoder (spec §1.6).
pub const L1: f32 = 0.01;
pub const L1_LAYERS: f32 = 26.0;

/// Υ and the autoencoder whose decoder turns its output into motion.
pub struct Regressor {
    pub layers: Vec<Layer>,
    pub store: ParamStore,
    pub cae: Autoencoder,
}

/// The prefix of the frozen CAE's parameters inside a trajectory-network checkpoint.
pub const CAE_PREFIX: &str = "cae/";
/// The checkpoint metadata key of the frozen CAE's architecture.
pub const CAE_ARCH_KEY: &str = "cae_arch";

/// Υ's layers for `hidden` output units and the given dropout.
pub fn layers(hidden: usize, dropout: f32) -> Vec<Layer> {
    let sizes = [INPUTS.len(), hidden / 4, hidden / 2, hidden];
    let widths = [45, 25, 15];
    let mut layers = Vec::new();
    for k in 0..3 {
        let conv = Conv1d { c_in: sizes[k], c_out: sizes[k + 1], width: widths[k] };
        layers.extend([
            Layer::Dropout(Dropout::new(dropout)),
            Layer::conv(conv, &format!("layer{}", k + 1), Store::Own),
            Layer::Act(Activation::Relu),
        ]);
    }
    layers.push(Layer::Pool);
    layers
}

/// `layers` reading their parameters from the frozen store instead.
pub fn frozen(layers: &[Layer]) -> Vec<Layer> {
    layers
        .iter()
        .cloned()
        .map(|mut layer| {
            match &mut layer {
                Layer::Conv { store, .. } | Layer::TiedConv { store, .. } | Layer::Bias { store, .. } => {
                    *store = Store::Frozen
                }
                _ => {}
            }
            layer
        })
        .collect()
}

impl Regressor {
    /// A fresh Υ for `cae`'s hidden units: Glorot-uniform weights from `seed`, zero biases.
    pub fn new(gpu: &Gpu, cae: Autoencoder, seed: Seed) -> Result<Self> {
        let layers = layers(cae.config.hidden, 0.25);
        let store = net::store_for(gpu, &layers)?;
        crate::init::initialise(gpu, &store, &layers, seed)?;
        Ok(Regressor { layers, store, cae })
    }

    /// The training path: Υ, then the CAE's decoder, frozen.
    pub fn training_layers(&self) -> Vec<Layer> {
        [self.layers.clone(), frozen(&self.cae.decoder)].concat()
    }

    /// The weight penalty on Υ's three kernels.
    pub fn objective(&self) -> Objective {
        Objective::weight_penalty(&self.layers, L1, L1_LAYERS)
    }

    /// Υ's store and, frozen, the CAE's.
    pub fn stores(&self) -> Stores<'_> {
        Stores { own: &self.store, frozen: Some(&self.cae.store) }
    }

    /// Υ(x): normalised trajectory and contacts `(batch, 7, frames)` to hidden units.
    pub fn hidden(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        net::infer(gpu, &self.layers, Stores::own(&self.store), x)
    }

    /// Φ†(Υ(x)): the motion (normalised, all channels) the trajectory asks for.
    pub fn synthesise(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        self.cae.decode(gpu, &self.hidden(gpu, x)?)
    }

    pub fn parameter_count(&self) -> usize {
        self.store.parameter_count()
    }
}

impl Network for Regressor {
    /// The trained CAE it drives.
    type Config = Autoencoder;
    const ARCHS: &'static [&'static str] = &["regressor"];
    const WHAT: &'static str = "a trajectory network";
    const TRAINED_BY: &'static str = "train regressor";

    fn fresh(gpu: &Gpu, cae: Autoencoder, seed: Seed) -> std::result::Result<Self, crate::Error> {
        Ok(Regressor::new(gpu, cae, seed)?)
    }

    /// The CAE from the parameters under [`CAE_PREFIX`] and the architecture under
    /// [`CAE_ARCH_KEY`]; Υ's outputs must be its hidden units.
    fn restore(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> std::result::Result<Self, crate::Error> {
        let inner = Checkpoint {
            arch: checkpoint.meta.get(CAE_ARCH_KEY).cloned().unwrap_or_default(),
            params: checkpoint
                .params
                .iter()
                .filter_map(|p| Some(Named { name: p.name.strip_prefix(CAE_PREFIX)?.into(), ..p.clone() }))
                .collect(),
            ..Checkpoint::default()
        };
        let cae = Autoencoder::restore(gpu, &inner, path)?;
        let hidden = network::kernel_shape(checkpoint, path, "layer3.weight")?[0];
        if hidden != cae.config.hidden {
            let problem = format!("Υ has {hidden} outputs, its CAE {} hidden units", cae.config.hidden);
            return Err(CheckpointError { path: path.into(), problem }.into());
        }
        let regressor = Regressor::new(gpu, cae, Seed(0))?;
        network::load_parameters(gpu, &regressor.store, checkpoint, path)?;
        Ok(regressor)
    }

    fn arch(&self) -> &'static str {
        Self::ARCHS[0]
    }

    fn title(&self) -> String {
        "trajectory network Υ: motion MSE through the frozen decoder".into()
    }

    fn layers(&self) -> Vec<Layer> {
        self.training_layers()
    }

    fn store(&self) -> &ParamStore {
        &self.store
    }

    fn stores(&self) -> Stores<'_> {
        Regressor::stores(self)
    }

    fn objective(&self, _shape: Shape) -> Objective {
        Regressor::objective(self)
    }

    fn inputs(&self) -> std::ops::Range<usize> {
        INPUTS
    }

    fn frame_multiple(&self) -> usize {
        self.cae.config.frame_multiple()
    }

    fn metadata(&self) -> Vec<(String, String)> {
        vec![(CAE_ARCH_KEY.into(), self.cae.config.arch.name().into())]
    }

    fn frozen_parameters(&self, gpu: &Gpu) -> std::result::Result<Vec<Named>, crate::Error> {
        let params = self.cae.named_parameters(gpu, Part::Value)?;
        Ok(params.into_iter().map(|p| Named { name: format!("{CAE_PREFIX}{}", p.name), ..p }).collect())
    }
}
