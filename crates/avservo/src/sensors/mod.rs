//! Sensors of the sampled loop: the camera as a sampled, noisy, late and lossy sensor, and the
//! joint encoders. Error models and their random draws: docs/architecture.md, "The sampling model".

pub mod camera;
pub mod encoder;
pub mod rng;

pub use camera::{CameraSensor, Frame};
pub use encoder::Encoders;
