//! avservo: adaptive visual servoing of planar robot manipulators without measuring the image
//! velocity (the paper of `docs/`), as a pure-Rust core.
//!
//! Blocks (one file each, equations numbered as in the paper): [`projection`], [`arm`],
//! [`regressor`], [`slotine_li`], [`cascade`], [`visual_servo`], [`reference`], [`sdu`], composed
//! in [`paper_law`] and sampled in [`paper_sampled`]; a config is resolved once by [`resolve`],
//! wired in [`closed_loop`] (continuous) or [`hybrid_loop`] (sampled), integrated by [`integrate`],
//! driven by [`simulate`]. The recorded signals are named once in [`signals`].

pub mod actuator;
pub mod adaptation;
pub mod arm;
pub mod baselines;
pub mod blocks;
pub mod cascade;
pub mod closed_loop;
pub mod config;
pub mod controller_kind;
pub mod delay_comp;
pub mod error;
pub mod hybrid_loop;
pub mod identification;
pub mod integrate;
pub mod open_loop;
pub mod paper_law;
pub mod paper_sampled;
pub mod plant;
pub mod plant_fixed;
pub mod projection;
pub mod reference;
pub mod regressor;
pub mod resolve;
pub mod robust;
pub mod sdu;
pub mod sensors;
pub mod signals;
pub mod simulate;
pub mod slotine_li;
pub mod start;
pub mod state;
pub mod supervisor;
pub mod visual_servo;

pub use closed_loop::ClosedLoop;
pub use config::Config;
pub use error::{AvError, Divergence};
pub use signals::{N_SIGNALS, SIGNAL_LAYOUT};
pub use simulate::{simulate, simulate_many, SimError, Trajectory};
pub use state::{State, N_STATE, STATE_LAYOUT};

// Former module names, kept for one release.
/// Renamed [`projection`] (the exact camera (1)-(2); the sampled camera is `sensors::camera`).
#[deprecated(note = "renamed avservo::projection")]
pub mod camera {
    pub use crate::projection::*;
}
/// Renamed [`paper_law`] (the paper's continuous law).
#[deprecated(note = "renamed avservo::paper_law")]
pub mod controller {
    pub use crate::paper_law::*;
}
/// Renamed [`paper_sampled`] (the paper's law at the controller rate).
#[deprecated(note = "renamed avservo::paper_sampled")]
pub mod sampled {
    pub use crate::paper_sampled::*;
}
/// Renamed [`controller_kind`] (the controller `controller.kind` chooses).
#[deprecated(note = "renamed avservo::controller_kind")]
pub mod any_controller {
    pub use crate::controller_kind::*;
}
