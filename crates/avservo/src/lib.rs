//! avservo: adaptive visual servoing of planar robot manipulators without measuring the image
//! velocity (the paper of `docs/`), as a pure-Rust core.
//!
//! Blocks (one file each, equations numbered as in the paper): [`camera`], [`arm`], [`regressor`],
//! [`slotine_li`], [`cascade`], [`visual_servo`], [`reference`], [`sdu`]; wired in [`closed_loop`],
//! integrated by [`integrate`], driven by [`simulate`].

pub mod actuator;
pub mod adaptation;
pub mod any_controller;
pub mod arm;
pub mod baselines;
pub mod blocks;
pub mod camera;
pub mod cascade;
pub mod closed_loop;
pub mod config;
pub mod controller;
pub mod delay_comp;
pub mod error;
pub mod hybrid_loop;
pub mod identification;
pub mod integrate;
pub mod plant;
pub mod reference;
pub mod regressor;
pub mod robust;
pub mod sampled;
pub mod sdu;
pub mod sensors;
pub mod simulate;
pub mod slotine_li;
pub mod start;
pub mod supervisor;
pub mod variant;
pub mod visual_servo;

pub use closed_loop::{ClosedLoop, State, N_SIGNALS, N_STATE, SIGNAL_LAYOUT, STATE_LAYOUT};
pub use config::Config;
pub use error::{AvError, Divergence};
pub use simulate::{simulate, simulate_many, SimError, Trajectory};
