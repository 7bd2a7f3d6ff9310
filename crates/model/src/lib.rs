//! Manifold's networks, built from `manifold-core` ops. Model code reads like the paper: a struct of
//! layers with `encode` and `decode` as separate methods, because the editor needs both.

pub mod autoencoder;
pub mod checkpoint;
pub mod error;
pub mod footstepper;
pub mod holden;
pub mod init;
pub mod manifold;
pub mod net;
pub mod network;
pub mod npz;
pub mod reference;
pub mod regressor;
pub mod search;
pub mod trainer;

pub use autoencoder::{Autoencoder, AutoencoderConfig};
pub use checkpoint::Checkpoint;
pub use error::Error;
pub use footstepper::Footstepper;
pub use net::TrainGraph;
pub use network::Network;
pub use regressor::Regressor;
