//! Pictures of motion: a self-contained HTML skeleton viewer ([`html`]) and PNG filmstrips ([`png`]),
//! both drawn from [`scene::ViewClip`]s.

pub mod error;
pub mod html;
pub mod plot;
pub mod png;
pub mod scene;

pub use error::{Error, Result};
pub use scene::ViewClip;
