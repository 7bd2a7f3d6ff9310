//! The trajectory network Υ (Holden, Saito, Komura 2016 §5; spec §1.5): the high-level controller
//! that maps a root trajectory and foot contacts to the CAE's hidden units, decoded by the frozen
//! CAE decoder into full-body motion.
//!
//! ```text
//! Υ:  [Dropout(0.25) → Conv(w) → ReLU] × 3 with 7→64 (w45), 64→128 (w25), 128→256 (w15) → MaxPool(2)
//! ```
//!
//! Its input is the last seven feature channels (root vx, vz, ω and the four contacts), normalised
//! with the CAE's statistics; 716,928 parameters at this shape.

use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::{Gpu, ParamStore, Result, Seed, Tensor};
use manifold_motion::layout;

use crate::autoencoder::Autoencoder;
use crate::net::{self, Layer, Objective, Store, Stores};

/// The feature channels Υ reads: root motion then contacts.
pub const INPUTS: std::ops::Range<usize> = layout::ROOT_MOTION.start..layout::CONTACTS.end;

/// The original's per-layer L1 factor and its nesting: 13 layers in Υ, averaged again with the
/// decoder (spec §1.6).
pub const L1: f32 = 0.01;
pub const L1_LAYERS: f32 = 26.0;

pub struct Regressor {
    pub layers: Vec<Layer>,
    pub store: ParamStore,
}

/// Υ's layers for `hidden` output units and the given dropout.
pub fn layers(hidden: usize, dropout: f32) -> Vec<Layer> {
    let sizes = [INPUTS.len(), hidden / 4, hidden / 2, hidden];
    let widths = [45, 25, 15];
    let mut layers = Vec::new();
    for k in 0..3 {
        let conv = Conv1d { c_in: sizes[k], c_out: sizes[k + 1], width: widths[k] };
        layers.extend([
            Layer::Dropout(dropout),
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
    /// A fresh Υ for a CAE of `hidden` units: Glorot-uniform weights from `seed`, zero biases.
    pub fn new(gpu: &Gpu, hidden: usize, seed: Seed) -> Result<Self> {
        let layers = layers(hidden, 0.25);
        let store = net::store_for(gpu, &layers)?;
        crate::init::initialise(gpu, &store, &layers, seed)?;
        Ok(Regressor { layers, store })
    }

    /// The training path: Υ, then the CAE's decoder, frozen.
    pub fn training_layers(&self, cae: &Autoencoder) -> Vec<Layer> {
        [self.layers.clone(), frozen(&cae.decoder)].concat()
    }

    /// The weight penalty on Υ's three kernels.
    pub fn objective(&self) -> Objective {
        Objective::weight_penalty(&self.layers, L1, L1_LAYERS)
    }

    /// Υ(x): normalised trajectory and contacts `(batch, 7, frames)` to hidden units.
    pub fn hidden(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        net::infer(gpu, &self.layers, Stores::own(&self.store), x)
    }

    /// Φ†(Υ(x)): the motion (normalised, all channels) the trajectory asks for.
    pub fn synthesise(&self, gpu: &Gpu, cae: &Autoencoder, x: &Tensor) -> Result<Tensor> {
        cae.decode(gpu, &self.hidden(gpu, x)?)
    }

    pub fn parameter_count(&self) -> usize {
        self.store.parameter_count()
    }
}
