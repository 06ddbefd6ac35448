//! The simulation config, its JSON form, and every range check (in one place: [`Config::validate`]).
//!
//! Field names and units follow `docs/api.md` and `docs/notation.md`.

use crate::error::AvError;
use serde::{Deserialize, Serialize};


/// Controller ticks of history the delay compensation keeps (`delay_comp::History`); bounds the latency it can align.
pub const HISTORY_TICKS: usize = 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// focal length f [m]
    pub f: f64,
    /// depth Z [m]
    #[serde(rename = "Z")]
    pub z: f64,
    /// scale factors [px/m]
    pub alpha_1: f64,
    pub alpha_2: f64,
    /// camera rotation phi [rad], in (-pi/2, pi/2)
    pub phi: f64,
    /// image offset y_c0 [px]; None: y_cd(0) - K_p k(q(0))
    pub y_c0: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    pub m1: f64,
    pub m2: f64,
    pub l1: f64,
    pub l2: f64,
    pub lc1: f64,
    pub lc2: f64,
    #[serde(rename = "I1")]
    pub i1: f64,
    #[serde(rename = "I2")]
    pub i2: f64,
    pub g: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CascadeReading {
    /// x_r = J qdot_r, dx_r/dt = v + lambda J sigma (eq. (14)-(15) with Cartesian sigma = J sigma)
    Consistent,
    /// dx_r/dt = v + lambda sigma, joint sigma as printed in Sec. 6
    Literal,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionSpace {
    /// Slotine-Li in joint space, as Sec. 6 simulates it
    Joint,
    /// Slotine-Li in Cartesian space, eq. (8)-(10) as written: damping K_D on sigma_c = J sigma
    Cartesian,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    #[serde(rename = "K_D")]
    pub k_d: [f64; 2],
    #[serde(rename = "lambda_")]
    pub lambda: f64,
    #[serde(rename = "Gamma")]
    pub gamma_a: [f64; 5],
    pub lambda_c: f64,
    pub lambda_0: f64,
    pub gamma_1: f64,
    pub gamma_2: f64,
    /// sgn(d_i) of eq. (41); None: from K_p's leading principal minors
    pub sgn_d: Option<[f64; 2]>,
    pub cascade: CascadeReading,
    /// space of the Slotine-Li law (8)-(10)
    pub motion: MotionSpace,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinusoidTerm {
    pub amplitude: [f64; 2],
    pub omega: f64,
    pub phase: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// eq. (48)-(49)
    Paper { w_r: f64, c1: f64, c2: f64, c3: f64, c4: f64, c5: f64 },
    Constant { value: [f64; 2] },
    Sinusoids { offset: [f64; 2], terms: Vec<SinusoidTerm> },
    Sampled { t: Vec<f64>, values: Vec<[f64; 2]> },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterInit {
    /// the paper's "nulls"
    Zero,
    /// each filter at the equilibrium of its input at t = 0 (docs/choices.md)
    SteadyState,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    pub q: [f64; 2],
    pub qdot: [f64; 2],
    pub y_cd: [f64; 2],
    pub ydot_cd: [f64; 2],
    pub theta_1: [f64; 3],
    pub theta_2: [f64; 2],
    pub a_hat: Option<[f64; 5]>,
    pub a_hat_ratio: f64,
    pub filters: FilterInit,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Dormand-Prince 5(4), adaptive
    Dopri5,
    /// Tsitouras 5(4), adaptive
    Tsit5,
    /// Dormand-Prince 8(5,3), adaptive
    Dop853,
    /// classical RK4, fixed step dt
    Rk4,
    /// variable-order (1-5) BDF/NDF of ode15s, adaptive (`integrate::bdf`)
    Bdf,
    /// variable-order (1-12) Adams-Moulton of LSODA's non-stiff mode, adaptive (`integrate::adams`)
    Adams,
    /// Adams and BDF with LSODA's automatic switching (`integrate::lsoda`)
    Lsoda,
}

impl Method {
    /// A multistep method: continuous loop only.
    pub fn is_multistep(self) -> bool {
        matches!(self, Method::Bdf | Method::Adams | Method::Lsoda)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    pub method: Method,
    pub duration: f64,
    pub rtol: f64,
    pub atol: f64,
    pub dt: f64,
    pub output_dt: f64,
    pub t_eval: Option<Vec<f64>>,
    pub max_steps: usize,
    pub singular_tol: f64,
}

/// Which loop runs (docs/architecture.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LoopMode {
    /// one ODE, exact continuous sensing (Sec. 6)
    #[default]
    Continuous,
    /// hybrid sampled-data loop: controller ticks, camera frames, ZOH torque
    Sampled,
}

/// What the visual-servo part does between frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum VsUpdate {
    /// runs at every controller tick on the held frame
    EveryTick,
    /// advanced and evaluated only at ticks with a new frame; v held in between (the default:
    /// it tracks better at camera rates below the controller rate, docs/architecture.md)
    #[default]
    OnFrame,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingConfig {
    pub mode: LoopMode,
    /// controller rate [Hz]
    pub controller_rate: f64,
    pub vs_update: VsUpdate,
    /// run seed; each random component draws its own stream from it
    pub seed: u64,
    /// the arm between events [s]: 0, the adaptive pair of solver.method; > 0, classic RK4 steps
    /// of at most this length (crate::plant_fixed)
    pub plant_rk4_step: f64,
}
impl Default for SamplingConfig {
    fn default() -> Self {
        SamplingConfig { mode: LoopMode::Continuous, controller_rate: 1000.0, vs_update: VsUpdate::OnFrame, seed: 0, plant_rk4_step: 0.0 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DropModel {
    /// independent drops with probability drop_rate
    #[default]
    Bernoulli,
    /// Gilbert two-state chain: stationary rate drop_rate, mean burst length burst_length
    Gilbert,
}

/// The camera as a sensor (sampled mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// frame rate [Hz]
    pub rate: f64,
    /// exposure-to-delivery latency [s]
    pub latency: f64,
    /// Gaussian pixel noise, standard deviation [px]
    pub noise_std: f64,
    /// quantization step [px]; 0: none
    pub quantization: f64,
    /// stationary probability that a frame is lost
    pub drop_rate: f64,
    pub drop_model: DropModel,
    /// mean burst length [frames] (gilbert)
    pub burst_length: f64,
    /// probability of an outlier frame
    pub outlier_rate: f64,
    /// outlier offset standard deviation [px]
    pub outlier_std: f64,
}
impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            rate: 60.0,
            latency: 0.0,
            noise_std: 0.0,
            quantization: 0.0,
            drop_rate: 0.0,
            drop_model: DropModel::Bernoulli,
            burst_length: 5.0,
            outlier_rate: 0.0,
            outlier_std: 50.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// the true joint velocity
    #[default]
    Exact,
    /// backward difference of the encoder counts, optionally low-pass filtered
    Difference,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderConfig {
    /// counts per revolution; 0: exact q
    pub counts_per_rev: u64,
    pub velocity: VelocitySource,
    /// cutoff of the first-order velocity filter [Hz]; 0: none
    pub velocity_cutoff: f64,
}
impl Default for EncoderConfig {
    fn default() -> Self {
        EncoderConfig { counts_per_rev: 0, velocity: VelocitySource::Exact, velocity_cutoff: 0.0 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// per-joint saturation |tau_i| <= tau_max_i [N m]; None: none
    pub tau_max: Option<[f64; 2]>,
    /// per-joint rate limit [N m/s]; None: none
    pub tau_rate_max: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// frames (camera) or ticks (encoders) a lost measurement is held before the safe stop
    pub hold_frames: u32,
    /// safe stop when |sin q2| falls below this
    pub sin_q2_min: f64,
    /// freeze the adaptation while the torque saturates (anti-windup)
    pub freeze_on_saturation: bool,
    /// damping of the safe stop, tau = -K_s qdot [N m s/rad]
    pub stop_damping: [f64; 2],
}
impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig { hold_frames: 10, sin_q2_min: 0.05, freeze_on_saturation: false, stop_damping: [50.0, 5.0] }
    }
}

/// Which controller runs (docs/baselines.md). Every kind but `paper` runs in the sampled loop only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// the paper's scheme (Fig. 1), with the options of `robust`
    #[default]
    Paper,
    /// Kelly (1996): image-based PD with gravity compensation, plus a desired-velocity feedforward
    Kelly,
    /// calibrated IBVS with a computed-torque velocity loop
    Ibvs,
    /// uncalibrated IBVS with a Broyden image-Jacobian estimate, same inner loop as `ibvs`
    Broyden,
    /// Cheah, Liu and Slotine (2006): adaptive Jacobian tracking with the image velocity
    AdaptiveJacobian,
}

impl ControllerKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::Paper => "paper",
            ControllerKind::Kelly => "kelly",
            ControllerKind::Ibvs => "ibvs",
            ControllerKind::Broyden => "broyden",
            ControllerKind::AdaptiveJacobian => "adaptive_jacobian",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
}

/// What the baselines believe of the camera: the true camera with these errors
/// (K_p_hat = (1 + scale_error) f/Z diag(-alpha_1, alpha_2) R(phi + phi_error)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    /// relative error of the scale f alpha_i / Z, > -1
    pub scale_error: f64,
    /// error of the rotation phi [rad]
    pub phi_error: f64,
    /// error of the image offset y_c0 [px]
    pub offset_error: [f64; 2],
}

/// Kelly (1996), with the feedforward of docs/baselines.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KellyConfig {
    /// image gain K_p [N/px], diagonal
    #[serde(rename = "K_p")]
    pub k_p: [f64; 2],
    /// joint damping K_v [N m s/rad], diagonal
    #[serde(rename = "K_v")]
    pub k_v: [f64; 2],
    /// add K_v qdot_d, qdot_d = (K_p_hat J)^-1 ydot_cd (0 in regulation)
    pub feedforward: bool,
}
impl Default for KellyConfig {
    fn default() -> Self {
        KellyConfig { k_p: [2.0, 2.0], k_v: [200.0, 20.0], feedforward: true }
    }
}

/// Image-based outer loop and computed-torque velocity loop (`ibvs`, and `broyden`'s loops).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IbvsConfig {
    /// image error rate lambda [1/s]
    #[serde(rename = "lambda_")]
    pub lambda: f64,
    /// velocity loop gain K_v [1/s], diagonal
    #[serde(rename = "K_v")]
    pub k_v: [f64; 2],
}
impl Default for IbvsConfig {
    fn default() -> Self {
        IbvsConfig { lambda: 10.0, k_v: [50.0, 50.0] }
    }
}

/// Broyden's image-Jacobian estimate (Jagersand 1997; Piepmeier et al. 2004).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BroydenConfig {
    /// update step alpha in (0, 1] (1: the secant condition holds after each update)
    pub alpha: f64,
    /// least joint motion |dq| between updates [rad]
    pub min_step: f64,
}
impl Default for BroydenConfig {
    fn default() -> Self {
        BroydenConfig { alpha: 1.0, min_step: 2e-3 }
    }
}

/// Cheah, Liu and Slotine (2006), image space, with the image velocity from filtered frame
/// differences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveJacobianConfig {
    /// alpha [1/s] of ydot_r = ydot_cd - alpha dy
    pub alpha: f64,
    /// image position gain K_p [N m/(rad px) per px/rad], diagonal
    #[serde(rename = "K_p")]
    pub k_p: [f64; 2],
    /// image velocity gain K_v, diagonal
    #[serde(rename = "K_v")]
    pub k_v: [f64; 2],
    /// joint damping K on s [N m s/rad], diagonal
    #[serde(rename = "K")]
    pub k: [f64; 2],
    /// kinematic adaptation gain L_k (scalar times I)
    #[serde(rename = "L_k")]
    pub l_k: f64,
    /// dynamic adaptation gain L_d, diagonal
    #[serde(rename = "L_d")]
    pub l_d: [f64; 5],
    /// cutoff of the first-order filter on frame differences [Hz]; 0: none
    pub velocity_cutoff: f64,
}
impl Default for AdaptiveJacobianConfig {
    fn default() -> Self {
        AdaptiveJacobianConfig {
            alpha: 10.0,
            k_p: [2e-3, 2e-3],
            k_v: [2e-4, 2e-4],
            k: [200.0, 20.0],
            l_k: 10.0,
            l_d: [20.0; 5],
            velocity_cutoff: 20.0,
        }
    }
}

/// Leakage of the paper's adaptation laws (10) and (41).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Leakage {
    #[default]
    None,
    /// sigma-modification: - sigma (x - x(0))
    Sigma,
    /// e1-modification: - sigma |e| (x - x(0))
    E1,
}

/// Robust modifications of the paper's adaptation laws (docs/baselines.md, Ioannou and Sun 1996).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RobustConfig {
    pub leakage: Leakage,
    /// leakage rate of theta (41) [1/s] (e1: per px)
    pub sigma_theta: f64,
    /// leakage rate of a_hat (10) [1/s] (e1: per rad/s)
    pub sigma_a: f64,
    /// dead zone of (41) on |e_ci| [px]; 0: none
    pub dead_zone_e: f64,
    /// dead zone of (10) on |sigma| [rad/s]; 0: none
    pub dead_zone_sigma: f64,
    /// projection box of theta = (theta_1, theta_2); None: none
    pub theta_min: Option<[f64; 5]>,
    pub theta_max: Option<[f64; 5]>,
    /// projection box of a_hat; None: none
    pub a_min: Option<[f64; 5]>,
    pub a_max: Option<[f64; 5]>,
}

/// Delay compensation of the real-camera variant (docs/real-camera.md, Sec. 2). Sampled loop only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CompensationConfig {
    /// frames carry the encoder angles latched at exposure (else: q at t_e from the tick history)
    pub exposure_encoders: bool,
    /// known latency [s]; None (nan): from the frame's exposure time
    pub latency: Option<f64>,
    /// y = y_meas + K_p_hat(theta) (k(q_now) - k(q_e))
    pub predictor: bool,
    /// error and regressor of (41) taken at the exposure time
    pub time_aligned: bool,
}

/// How the sampled updates of a_hat and theta are discretized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Discretization {
    /// forward Euler (the paper's sampled scheme)
    #[default]
    Euler,
    /// linearly implicit gradient step (I + h Gamma Y'Y)^{-1}: stable for any gain
    Implicit,
}

/// The sampled adaptation of the real-camera variant (docs/real-camera.md, Sec. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptationConfig {
    pub discretization: Discretization,
    /// normalized gradient: gamma / (1 + mu_theta |Psi|^2), Gamma / (1 + mu_a |Y|^2)
    pub normalized: bool,
    pub mu_theta: f64,
    pub mu_a: f64,
    /// per-parameter gains of theta_1 (3) and theta_2 (2); None: control.gamma_1, gamma_2
    pub gamma_theta_1: Option<[f64; 3]>,
    pub gamma_theta_2: Option<[f64; 2]>,
    /// event `adaptation_stiff` when the Euler step's h Psi'Gamma Psi or h lambda_max(Y Gamma Y') reaches this
    pub warn_ratio: f64,
}
impl Default for AdaptationConfig {
    fn default() -> Self {
        AdaptationConfig { discretization: Discretization::Euler, normalized: false, mu_theta: 0.0, mu_a: 0.0, gamma_theta_1: None, gamma_theta_2: None, warn_ratio: 1.0 }
    }
}

/// Where theta(0) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Theta0 {
    /// initial.theta_1, initial.theta_2
    #[default]
    Config,
    /// from a rough camera guess (guess_phi, guess_scale)
    Guess,
    /// from an identification motion at start-up
    Identify,
}

/// A start a real robot can make (docs/real-camera.md, Sec. 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// [s] the reference blended in from the first frame's y_c; 0: none
    pub reference_blend: f64,
    pub theta0: Theta0,
    /// [rad] rough camera roll
    pub guess_phi: f64,
    /// [px/m] rough image scale f alpha / Z (signed); None (nan): unset
    pub guess_scale: Option<f64>,
    /// [s] identification motion (theta0 = "identify")
    pub identify_duration: f64,
    /// [rad] its joint moves
    pub identify_amplitude: f64,
}
impl Default for StartConfig {
    fn default() -> Self {
        StartConfig { reference_blend: 0.0, theta0: Theta0::Config, guess_phi: 0.0, guess_scale: None, identify_duration: 0.5, identify_amplitude: 0.05 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub camera: CameraConfig,
    pub arm: ArmConfig,
    pub control: ControlConfig,
    pub reference: ReferenceConfig,
    pub initial: InitialConfig,
    pub solver: SolverConfig,
    #[serde(default)]
    pub sampling: SamplingConfig,
    #[serde(default)]
    pub vision: VisionConfig,
    #[serde(default)]
    pub encoder: EncoderConfig,
    #[serde(default)]
    pub actuator: ActuatorConfig,
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    #[serde(default)]
    pub controller: ControllerConfig,
    #[serde(default)]
    pub calibration: CalibrationConfig,
    #[serde(default)]
    pub kelly: KellyConfig,
    #[serde(default)]
    pub ibvs: IbvsConfig,
    #[serde(default)]
    pub broyden: BroydenConfig,
    #[serde(default)]
    pub adaptive_jacobian: AdaptiveJacobianConfig,
    #[serde(default)]
    pub robust: RobustConfig,
    #[serde(default)]
    pub compensation: CompensationConfig,
    #[serde(default)]
    pub adaptation: AdaptationConfig,
    #[serde(default)]
    pub start: StartConfig,
}

/// Longest latency, in camera periods (the delivery ring holds LATENCY_RING frames).
pub const LATENCY_RING: usize = 64;

/// Time of the k-th sample of a rate [Hz] in ns: round(k 1e9 / rate), without drift.
#[inline]
pub fn schedule_ns(k: u64, rate_hz: f64) -> u64 {
    (k as f64 * 1e9 / rate_hz).round() as u64
}

fn finite(field: &str, x: f64) -> Result<(), AvError> {
    if x.is_finite() { Ok(()) } else { Err(AvError::range(field, x, "finite")) }
}
fn positive(field: &str, x: f64) -> Result<(), AvError> {
    if x.is_finite() && x > 0.0 { Ok(()) } else { Err(AvError::range(field, x, "finite and > 0")) }
}
fn nonneg(field: &str, x: f64) -> Result<(), AvError> {
    if x.is_finite() && x >= 0.0 { Ok(()) } else { Err(AvError::range(field, x, "finite and >= 0")) }
}
fn all(field: &str, xs: &[f64], check: fn(&str, f64) -> Result<(), AvError>) -> Result<(), AvError> {
    for (i, &x) in xs.iter().enumerate() {
        check(&format!("{field}[{i}]"), x)?;
    }
    Ok(())
}
fn sign(field: &str, xs: &[f64; 2]) -> Result<(), AvError> {
    for (i, &x) in xs.iter().enumerate() {
        if x != 1.0 && x != -1.0 {
            return Err(AvError::range(&format!("{field}[{i}]"), x, "+1 or -1"));
        }
    }
    Ok(())
}


impl CameraConfig {
    pub fn validate(&self) -> Result<(), AvError> {
        let c = self;
        positive("camera.f", c.f)?;
        finite("camera.Z", c.z)?;
        if c.z == 0.0 {
            return Err(AvError::range("camera.Z", c.z, "finite and nonzero"));
        }
        positive("camera.alpha_1", c.alpha_1)?;
        positive("camera.alpha_2", c.alpha_2)?;
        finite("camera.phi", c.phi)?;
        let half_pi = std::f64::consts::FRAC_PI_2;
        if !(c.phi > -half_pi && c.phi < half_pi) {
            return Err(AvError::range("camera.phi", c.phi, "in (-pi/2, pi/2)"));
        }
        if let Some(y0) = &c.y_c0 {
            all("camera.y_c0", y0, finite)?;
        }
        Ok(())
    }
}

impl ArmConfig {
    pub fn validate(&self) -> Result<(), AvError> {
        let a = self;
        positive("arm.m1", a.m1)?;
        positive("arm.m2", a.m2)?;
        positive("arm.l1", a.l1)?;
        positive("arm.l2", a.l2)?;
        nonneg("arm.lc1", a.lc1)?;
        nonneg("arm.lc2", a.lc2)?;
        nonneg("arm.I1", a.i1)?;
        nonneg("arm.I2", a.i2)?;
        nonneg("arm.g", a.g)?;
        if a.i2 + a.m2 * a.lc2 * a.lc2 <= 0.0 {
            return Err(AvError::range("arm.I2", a.i2, "> 0 when arm.lc2 = 0 (M must be positive definite)"));
        }
        Ok(())
    }
}

impl Config {
    pub fn from_json(s: &str) -> Result<Config, AvError> {
        // serde_path_to_error: the error names the field (e.g. `controller.kind: unknown variant ...`)
        let c: Config = serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(s)).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            AvError::Parse(if path == "." { inner.to_string() } else { format!("{path}: {inner}") })
        })?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("config serializes")
    }

    /// All range checks of the project.
    pub fn validate(&self) -> Result<(), AvError> {
        self.camera.validate()?;
        self.arm.validate()?;
        let k = &self.control;
        all("control.K_D", &k.k_d, positive)?;
        positive("control.lambda_", k.lambda)?;
        all("control.Gamma", &k.gamma_a, positive)?;
        positive("control.lambda_c", k.lambda_c)?;
        positive("control.lambda_0", k.lambda_0)?;
        nonneg("control.gamma_1", k.gamma_1)?;
        nonneg("control.gamma_2", k.gamma_2)?;
        if let Some(s) = &k.sgn_d {
            sign("control.sgn_d", s)?;
        }
        self.validate_reference()?;
        let i = &self.initial;
        all("initial.q", &i.q, finite)?;
        all("initial.qdot", &i.qdot, finite)?;
        all("initial.y_cd", &i.y_cd, finite)?;
        all("initial.ydot_cd", &i.ydot_cd, finite)?;
        all("initial.theta_1", &i.theta_1, finite)?;
        all("initial.theta_2", &i.theta_2, finite)?;
        if let Some(ah) = &i.a_hat {
            all("initial.a_hat", ah, finite)?;
        }
        finite("initial.a_hat_ratio", i.a_hat_ratio)?;
        let s = &self.solver;
        positive("solver.duration", s.duration)?;
        positive("solver.rtol", s.rtol)?;
        positive("solver.atol", s.atol)?;
        positive("solver.dt", s.dt)?;
        if s.method == Method::Rk4 && s.dt > s.duration {
            return Err(AvError::range("solver.dt", s.dt, &format!("<= solver.duration = {}", s.duration)));
        }
        positive("solver.output_dt", s.output_dt)?;
        if s.t_eval.is_none() && s.duration / s.output_dt > MAX_OUTPUT_SAMPLES as f64 {
            return Err(AvError::range(
                "solver.output_dt",
                s.output_dt,
                &format!(">= solver.duration / {MAX_OUTPUT_SAMPLES} = {:e} (at most {MAX_OUTPUT_SAMPLES} output samples)", s.duration / MAX_OUTPUT_SAMPLES as f64),
            ));
        }
        if s.max_steps == 0 {
            return Err(AvError::range("solver.max_steps", 0, ">= 1"));
        }
        // 0 would let a run pass q2 = 0, where J is singular and tau unbounded (assumption A2)
        if !(s.singular_tol > 0.0 && s.singular_tol < 1.0) {
            return Err(AvError::range("solver.singular_tol", s.singular_tol, "in (0, 1): 0 lets the arm reach the singular q2 = 0 (assumption A2)"));
        }
        if let Some(te) = &s.t_eval {
            if te.len() > MAX_OUTPUT_SAMPLES {
                return Err(AvError::Shape { field: "solver.t_eval".into(), expected: format!("at most {MAX_OUTPUT_SAMPLES} times"), got: te.len().to_string() });
            }
            if te.is_empty() {
                return Err(AvError::Shape { field: "solver.t_eval".into(), expected: "at least 1 time".into(), got: "0".into() });
            }
            for (j, &t) in te.iter().enumerate() {
                if !(t.is_finite() && t >= 0.0 && t <= s.duration) {
                    return Err(AvError::range(&format!("solver.t_eval[{j}]"), t, &format!("in [0, solver.duration = {}]", s.duration)));
                }
                if j > 0 && t <= te[j - 1] {
                    return Err(AvError::range(&format!("solver.t_eval[{j}]"), t, "strictly increasing"));
                }
            }
        }
        self.validate_sampling()?;
        self.validate_controllers()?;
        self.validate_variant()
    }

    /// Whether any option of the real-camera variant (compensation, adaptation, start) is set.
    pub fn variant_on(&self) -> bool {
        self.compensation != CompensationConfig::default() || self.adaptation != AdaptationConfig::default() || self.start != StartConfig::default()
    }

    /// Ranges of the real-camera variant (docs/real-camera.md).
    fn validate_variant(&self) -> Result<(), AvError> {
        let c = &self.compensation;
        if let Some(l) = c.latency {
            nonneg("compensation.latency", l)?;
        }
        let a = &self.adaptation;
        nonneg("adaptation.mu_theta", a.mu_theta)?;
        nonneg("adaptation.mu_a", a.mu_a)?;
        if let Some(g) = &a.gamma_theta_1 {
            all("adaptation.gamma_theta_1", g, nonneg)?;
        }
        if let Some(g) = &a.gamma_theta_2 {
            all("adaptation.gamma_theta_2", g, nonneg)?;
        }
        positive("adaptation.warn_ratio", a.warn_ratio)?;
        let s = &self.start;
        nonneg("start.reference_blend", s.reference_blend)?;
        finite("start.guess_phi", s.guess_phi)?;
        if let Some(g) = s.guess_scale {
            if !(g.is_finite() && g != 0.0) {
                return Err(AvError::range("start.guess_scale", g, "finite and nonzero"));
            }
        } else if s.theta0 == Theta0::Guess {
            return Err(AvError::range("start.guess_scale", "nan", "set (finite, nonzero px/m) when start.theta0 = \"guess\""));
        }
        positive("start.identify_duration", s.identify_duration)?;
        positive("start.identify_amplitude", s.identify_amplitude)?;
        if !self.variant_on() {
            return Ok(());
        }
        let field = if c != &CompensationConfig::default() { "compensation" } else if a != &AdaptationConfig::default() { "adaptation" } else { "start" };
        if self.sampling.mode != LoopMode::Sampled {
            return Err(AvError::range(field, "set", "at its defaults in sampling.mode = \"continuous\" (the real-camera options act in the sampled loop: set sampling.mode = \"sampled\")"));
        }
        if self.controller.kind != ControllerKind::Paper {
            return Err(AvError::range("controller.kind", self.controller.kind.as_str(), &format!("\"paper\" when {field}.* is set (the real-camera options modify the paper's scheme)")));
        }
        if self.robust != RobustConfig::default() {
            return Err(AvError::range(field, "set", "at its defaults when a robust.* modification is set (the two are not combined)"));
        }
        let lag = self.vision.latency.max(c.latency.unwrap_or(0.0));
        let cap = (HISTORY_TICKS - 4) as f64 / self.sampling.controller_rate;
        if lag > cap {
            let f = if c.latency.unwrap_or(0.0) > self.vision.latency { "compensation.latency" } else { "vision.latency" };
            return Err(AvError::range(f, lag, &format!("<= {cap:.6} s ({} controller ticks of history)", HISTORY_TICKS - 4)));
        }
        Ok(())
    }

    /// The baselines' and the robust modifications' ranges (docs/baselines.md).
    fn validate_controllers(&self) -> Result<(), AvError> {
        let kind = self.controller.kind;
        if kind != ControllerKind::Paper && self.sampling.mode != LoopMode::Sampled {
            return Err(AvError::range(
                "controller.kind",
                kind.as_str(),
                "\"paper\" in sampling.mode = \"continuous\" (the baselines run in the sampled loop: set sampling.mode = \"sampled\")",
            ));
        }
        let c = &self.calibration;
        if !(c.scale_error.is_finite() && c.scale_error > -1.0) {
            return Err(AvError::range("calibration.scale_error", c.scale_error, "finite and > -1"));
        }
        finite("calibration.phi_error", c.phi_error)?;
        let phi = self.camera.phi + c.phi_error;
        if !(phi > -std::f64::consts::FRAC_PI_2 && phi < std::f64::consts::FRAC_PI_2) {
            return Err(AvError::range("calibration.phi_error", c.phi_error, &format!("such that camera.phi + phi_error is in (-pi/2, pi/2) (camera.phi = {})", self.camera.phi)));
        }
        all("calibration.offset_error", &c.offset_error, finite)?;
        let k = &self.kelly;
        all("kelly.K_p", &k.k_p, positive)?;
        all("kelly.K_v", &k.k_v, positive)?;
        let b = &self.ibvs;
        positive("ibvs.lambda_", b.lambda)?;
        all("ibvs.K_v", &b.k_v, positive)?;
        let br = &self.broyden;
        if !(br.alpha.is_finite() && br.alpha > 0.0 && br.alpha <= 1.0) {
            return Err(AvError::range("broyden.alpha", br.alpha, "in (0, 1]"));
        }
        positive("broyden.min_step", br.min_step)?;
        let a = &self.adaptive_jacobian;
        positive("adaptive_jacobian.alpha", a.alpha)?;
        all("adaptive_jacobian.K_p", &a.k_p, positive)?;
        all("adaptive_jacobian.K_v", &a.k_v, nonneg)?;
        all("adaptive_jacobian.K", &a.k, positive)?;
        nonneg("adaptive_jacobian.L_k", a.l_k)?;
        all("adaptive_jacobian.L_d", &a.l_d, nonneg)?;
        nonneg("adaptive_jacobian.velocity_cutoff", a.velocity_cutoff)?;
        let r = &self.robust;
        if kind != ControllerKind::Paper && *r != RobustConfig::default() {
            return Err(AvError::range("controller.kind", kind.as_str(), "\"paper\" when a robust.* modification is set (they modify the paper's laws (10) and (41) only)"));
        }
        nonneg("robust.sigma_theta", r.sigma_theta)?;
        nonneg("robust.sigma_a", r.sigma_a)?;
        if r.leakage != Leakage::None && r.sigma_theta == 0.0 && r.sigma_a == 0.0 {
            return Err(AvError::range("robust.sigma_theta", 0.0, "> 0 (or robust.sigma_a > 0) when robust.leakage is not \"none\""));
        }
        nonneg("robust.dead_zone_e", r.dead_zone_e)?;
        nonneg("robust.dead_zone_sigma", r.dead_zone_sigma)?;
        let boxed = |name: &str, lo: &Option<[f64; 5]>, hi: &Option<[f64; 5]>, x0: &[f64; 5]| -> Result<(), AvError> {
            match (lo, hi) {
                (None, None) => Ok(()),
                (Some(_), None) | (None, Some(_)) => Err(AvError::Parse(format!("robust.{name}_min and robust.{name}_max must be given together"))),
                (Some(lo), Some(hi)) => {
                    all(&format!("robust.{name}_min"), lo, finite)?;
                    all(&format!("robust.{name}_max"), hi, finite)?;
                    for i in 0..5 {
                        if lo[i] > hi[i] {
                            return Err(AvError::range(&format!("robust.{name}_min[{i}]"), lo[i], &format!("<= robust.{name}_max[{i}] = {}", hi[i])));
                        }
                        if !(x0[i] >= lo[i] && x0[i] <= hi[i]) {
                            let (side, v) = if x0[i] < lo[i] { ("min", lo[i]) } else { ("max", hi[i]) };
                            return Err(AvError::range(&format!("robust.{name}_{side}[{i}]"), v, &format!("such that the initial value {} lies in [{name}_min, {name}_max] = [{}, {}]", x0[i], lo[i], hi[i])));
                        }
                    }
                    Ok(())
                }
            }
        };
        let i = &self.initial;
        let theta0 = [i.theta_1[0], i.theta_1[1], i.theta_1[2], i.theta_2[0], i.theta_2[1]];
        boxed("theta", &r.theta_min, &r.theta_max, &theta0)?;
        if let Some(a0) = &i.a_hat {
            boxed("a", &r.a_min, &r.a_max, a0)?;
        } else if r.a_min.is_some() != r.a_max.is_some() {
            return Err(AvError::Parse("robust.a_min and robust.a_max must be given together".into()));
        }
        Ok(())
    }

    fn validate_sampling(&self) -> Result<(), AvError> {
        let between = |field: &str, x: f64, lo: f64, hi: f64, range: &str| {
            if x.is_finite() && x >= lo && x <= hi { Ok(()) } else { Err(AvError::range(field, x, range)) }
        };
        let s = &self.sampling;
        between("sampling.controller_rate", s.controller_rate, 1e-3, 1e6, "in [1e-3, 1e6] Hz")?;
        nonneg("sampling.plant_rk4_step", s.plant_rk4_step)?;
        let v = &self.vision;
        between("vision.rate", v.rate, 1e-3, 1e6, "in [1e-3, 1e6] Hz")?;
        nonneg("vision.latency", v.latency)?;
        let t_v = 1.0 / v.rate;
        if v.latency > (LATENCY_RING - 2) as f64 * t_v {
            return Err(AvError::range(
                "vision.latency",
                v.latency,
                &format!("<= {} camera periods = {:.6} s at vision.rate = {} Hz", LATENCY_RING - 2, (LATENCY_RING - 2) as f64 * t_v, v.rate),
            ));
        }
        nonneg("vision.noise_std", v.noise_std)?;
        nonneg("vision.quantization", v.quantization)?;
        between("vision.drop_rate", v.drop_rate, 0.0, 0.99, "in [0, 0.99]")?;
        between("vision.burst_length", v.burst_length, 1.0, 1e6, "in [1, 1e6] frames")?;
        if v.drop_model == DropModel::Gilbert && v.drop_rate > 0.0 {
            let p_gb = v.drop_rate / (v.burst_length * (1.0 - v.drop_rate));
            if p_gb > 1.0 {
                return Err(AvError::range(
                    "vision.burst_length",
                    v.burst_length,
                    &format!(">= drop_rate / (1 - drop_rate) = {:.4} for vision.drop_rate = {}", v.drop_rate / (1.0 - v.drop_rate), v.drop_rate),
                ));
            }
        }
        between("vision.outlier_rate", v.outlier_rate, 0.0, 1.0, "in [0, 1]")?;
        nonneg("vision.outlier_std", v.outlier_std)?;
        let e = &self.encoder;
        if e.counts_per_rev > 1u64 << 40 {
            return Err(AvError::range("encoder.counts_per_rev", e.counts_per_rev, "<= 2^40 (0: exact)"));
        }
        nonneg("encoder.velocity_cutoff", e.velocity_cutoff)?;
        let a = &self.actuator;
        if let Some(m) = &a.tau_max {
            all("actuator.tau_max", m, positive)?;
        }
        if let Some(m) = &a.tau_rate_max {
            all("actuator.tau_rate_max", m, positive)?;
        }
        let sv = &self.supervisor;
        between("supervisor.sin_q2_min", sv.sin_q2_min, 0.0, 0.999, "in [0, 0.999]")?;
        all("supervisor.stop_damping", &sv.stop_damping, nonneg)?;
        if s.mode == LoopMode::Sampled && self.solver.method == Method::Rk4 {
            return Err(AvError::range("solver.method", "rk4", "dopri5, tsit5 or dop853 in sampling.mode = \"sampled\" (the plant needs dense output)"));
        }
        if s.mode == LoopMode::Sampled && self.solver.method.is_multistep() {
            let name = match self.solver.method {
                Method::Adams => "adams",
                Method::Lsoda => "lsoda",
                _ => "bdf",
            };
            return Err(AvError::range("solver.method", name, "dopri5, tsit5 or dop853 in sampling.mode = \"sampled\" (the torque jumps at every tick and a multistep method would restart at order 1 each time)"));
        }
        Ok(())
    }

    fn validate_reference(&self) -> Result<(), AvError> {
        match &self.reference {
            ReferenceConfig::Paper { w_r, c1, c2, c3, c4, c5 } => {
                nonneg("reference.w_r", *w_r)?;
                for (n, v) in [("c1", c1), ("c2", c2), ("c3", c3), ("c4", c4), ("c5", c5)] {
                    finite(&format!("reference.{n}"), *v)?;
                }
            }
            ReferenceConfig::Constant { value } => all("reference.value", value, finite)?,
            ReferenceConfig::Sinusoids { offset, terms } => {
                all("reference.offset", offset, finite)?;
                for (j, term) in terms.iter().enumerate() {
                    all(&format!("reference.terms[{j}].amplitude"), &term.amplitude, finite)?;
                    finite(&format!("reference.terms[{j}].omega"), term.omega)?;
                    all(&format!("reference.terms[{j}].phase"), &term.phase, finite)?;
                }
            }
            ReferenceConfig::Sampled { t, values } => {
                if t.len() != values.len() {
                    return Err(AvError::Shape {
                        field: "reference.values".into(),
                        expected: format!("{} rows (one per reference.t)", t.len()),
                        got: format!("{} rows", values.len()),
                    });
                }
                if t.is_empty() {
                    return Err(AvError::Shape { field: "reference.t".into(), expected: "at least 1 sample".into(), got: "0".into() });
                }
                for (j, &tj) in t.iter().enumerate() {
                    finite(&format!("reference.t[{j}]"), tj)?;
                    if j > 0 && tj <= t[j - 1] {
                        return Err(AvError::range(&format!("reference.t[{j}]"), tj, "strictly increasing"));
                    }
                    all(&format!("reference.values[{j}]"), &values[j], finite)?;
                }
            }
        }
        Ok(())
    }
}

/// Largest output grid (samples); a run stores 61 floats per sample.
pub const MAX_OUTPUT_SAMPLES: usize = 5_000_000;

/// Names of the built-in presets.
pub const PRESETS: [&str; 3] = ["paper", "default", "real_camera"];

impl Config {
    /// Section 6 of the paper, literally: gamma_1 = gamma_2 = 10 and all other initial states null.
    /// Values the paper does not give (y_c0, solver settings) are our choices; see `avservo.provenance`.
    pub fn paper() -> Config {
        Config {
            camera: CameraConfig { f: 0.008, z: -0.632, alpha_1: 72727.0, alpha_2: 72727.0, phi: 1.0, y_c0: None },
            arm: ArmConfig { m1: 23.902, m2: 3.88, l1: 0.45, l2: 0.55, lc1: 0.091, lc2: 0.048, i1: 1.266, i2: 0.093, g: 9.8 },
            control: ControlConfig {
                k_d: [200.0, 20.0],
                lambda: 10.0,
                gamma_a: [20.0; 5],
                lambda_c: 10.0,
                lambda_0: 10.0,
                gamma_1: 10.0,
                gamma_2: 10.0,
                sgn_d: None,
                cascade: CascadeReading::Consistent,
                motion: MotionSpace::Joint,
            },
            reference: ReferenceConfig::Paper { w_r: 1.0, c1: 50.0, c2: 300.0, c3: 200.0, c4: 50.0, c5: 1.6 },
            initial: InitialConfig {
                q: [-std::f64::consts::PI / 20.0, std::f64::consts::FRAC_PI_2],
                qdot: [0.0, 0.0],
                y_cd: [400.3, 355.7],
                ydot_cd: [0.0, 0.0],
                theta_1: [1e-3, 0.0, 0.0],
                theta_2: [0.0, -1e-3],
                a_hat: None,
                a_hat_ratio: 0.9,
                filters: FilterInit::Zero,
            },
            solver: SolverConfig {
                method: Method::Dopri5,
                duration: 100.0,
                rtol: 1e-8,
                atol: 1e-8,
                dt: 1e-4,
                output_dt: 0.01,
                t_eval: None,
                max_steps: 2_000_000,
                singular_tol: 1e-3,
            },
            sampling: SamplingConfig::default(),
            vision: VisionConfig::default(),
            encoder: EncoderConfig::default(),
            actuator: ActuatorConfig::default(),
            supervisor: SupervisorConfig::default(),
            controller: ControllerConfig::default(),
            calibration: CalibrationConfig::default(),
            kelly: KellyConfig::default(),
            ibvs: IbvsConfig::default(),
            broyden: BroydenConfig::default(),
            adaptive_jacobian: AdaptiveJacobianConfig::default(),
            robust: RobustConfig::default(),
            compensation: CompensationConfig::default(),
            adaptation: AdaptationConfig::default(),
            start: StartConfig::default(),
        }
    }

    /// The paper's values with a tractable adaptation gain and the steady-state filter start
    /// (pitfalls items 3 and 4; the reproduction report shows the evidence), integrated by
    /// Tsitouras 5(4), the method on the work-precision front for this loop (docs/choices.md).
    pub fn default_preset() -> Config {
        let mut c = Config::paper();
        c.control.gamma_1 = 3e-6;
        c.control.gamma_2 = 3e-6;
        c.initial.filters = FilterInit::SteadyState;
        c.solver.method = Method::Tsit5;
        c
    }

    /// The real-camera variant (docs/real-camera.md): `default` in the sampled loop with a 60 Hz
    /// camera and 0.5 px noise, the delay compensation, the implicit adaptation, the blended start
    /// and theta(0) identified at start-up. A first design: gamma 1e-6, Gamma 2 (docs/real-camera.md).
    pub fn real_camera() -> Config {
        let mut c = Config::default_preset();
        c.sampling.mode = LoopMode::Sampled;
        c.sampling.vs_update = VsUpdate::EveryTick;
        c.vision.rate = 60.0;
        c.vision.noise_std = 0.5;
        c.control.gamma_1 = 1e-6;
        c.control.gamma_2 = 1e-6;
        c.control.gamma_a = [2.0; 5];
        c.compensation = CompensationConfig { exposure_encoders: true, latency: None, predictor: true, time_aligned: true };
        c.adaptation.discretization = Discretization::Implicit;
        c.start.reference_blend = 3.0;
        c.start.theta0 = Theta0::Identify;
        c
    }

    pub fn preset(name: &str) -> Result<Config, AvError> {
        match name {
            "paper" => Ok(Config::paper()),
            "default" => Ok(Config::default_preset()),
            "real_camera" => Ok(Config::real_camera()),
            _ => Err(AvError::Parse(format!("unknown preset {name:?}; valid presets: {}", PRESETS.join(", ")))),
        }
    }
}
