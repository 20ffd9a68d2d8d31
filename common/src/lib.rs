//! `haptic-common`: what every stage shares and nothing stage-specific: the one seeded
//! random generator ([`SeededRng`]), medians and quantiles ([`stats`]), atomic file
//! writes ([`fs`]), SHA-256 digests of files ([`digest`]) and the RGB [`Image`].
//!
//! It depends on no other crate of the workspace.

pub mod digest;
pub mod fs;
pub mod image;
pub mod rng;
pub mod stats;

pub use fs::{WriteError, write_atomic};
pub use image::Image;
pub use rng::SeededRng;
