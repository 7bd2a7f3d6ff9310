//! Editing motion in a manifold's hidden space (Holden, Saito, Komura 2016 §7; spec §1.10): start
//! from hidden units H (a clip's encoding, or the trajectory network's output), and move H alone by
//! Adam so that the decoded motion V(H) = Φ†(H)·std + mean satisfies a cost: feet that do not
//! slide, bones that keep their length, a trajectory, joints pinned in place, hidden units near a
//! content clip's.
//!
//! | piece | where |
//! |---|---|
//! | the decoder, its spread depool folded into the conv | [`decoder`] |
//! | the encoder a style term can measure the decoded motion through | [`encoder`] |
//! | cost terms and the skeleton's channels | [`cost`] |
//! | the GPU graph: decode, gradients, Adam on H, in few submits | [`graph`] |
//! | the same cost and gradient from the engine's CPU references | [`mod@reference`] |
//! | clips longer than one pass: overlapping chunks, blended seams | [`chunks`] |
//! | blends and transitions in hidden space, and the naive blend beside them | [`blend`] |
//! | what a broken capture still knows, and plain interpolation over its gaps | [`fill`] |
//! | synthesis from a trajectory: Γ, F(ω, τ), Υ, the decoder, the edit | [`synthesis`] |
//! | style transfer (two passes) and the nearest-centroid style classifier | [`style`] |
//!
//! Why a graph of its own rather than the model crate's `TrainGraph`: training and editing
//! differentiate different things. A training step differentiates a loss with respect to weights
//! and runs every layer; editing differentiates a cost of the decoder's output with respect to the
//! decoder's *input*, through one frozen linear layer, and runs hundreds of times on one clip. The
//! model crate owns the networks; the editor owns what is done with a decoder, and folds that
//! decoder into the form that suits it (half the work, [`decoder`]).

pub mod blend;
pub mod chunks;
pub mod cost;
pub mod decoder;
pub mod encoder;
pub mod error;
pub mod fill;
pub mod graph;
pub mod reference;
pub mod style;
pub mod synthesis;

pub use cost::{Cost, Term};
pub use decoder::Decoder;
pub use encoder::Encoder;
pub use error::{Error, Result};
pub use graph::{EDIT_ADAM, EditGraph, Statistics};
