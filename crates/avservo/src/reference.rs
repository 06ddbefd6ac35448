//! Reference r(t) and the reference model (18): y_cd = G_m(s) r, G_m = lambda_c^2/(s + lambda_c)^2 I.

use crate::config::{ReferenceConfig, SinusoidTerm};
use nalgebra::Vector2;

#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// eq. (48)-(49), with the phase c5 kept as (sin c5, cos c5)
    Paper { w_r: f64, c1: f64, c2: f64, c3: f64, c4: f64, sin_c5: f64, cos_c5: f64 },
    Constant(Vector2<f64>),
    /// r_i = offset_i + sum_k A_ki sin(omega_k t + phase_ki)
    Sinusoids { offset: Vector2<f64>, terms: Vec<SinusoidTerm> },
    /// linear interpolation, held constant outside [t_0, t_end]
    Sampled { t: Vec<f64>, values: Vec<[f64; 2]> },
}

impl Reference {
    pub fn new(c: &ReferenceConfig) -> Self {
        match c {
            ReferenceConfig::Paper { w_r, c1, c2, c3, c4, c5 } => {
                let (sin_c5, cos_c5) = c5.sin_cos();
                Reference::Paper { w_r: *w_r, c1: *c1, c2: *c2, c3: *c3, c4: *c4, sin_c5, cos_c5 }
            }
            ReferenceConfig::Constant { value } => Reference::Constant(Vector2::from(*value)),
            ReferenceConfig::Sinusoids { offset, terms } => {
                Reference::Sinusoids { offset: Vector2::from(*offset), terms: terms.clone() }
            }
            ReferenceConfig::Sampled { t, values } => Reference::Sampled { t: t.clone(), values: values.clone() },
        }
    }

    #[inline(always)]
    pub fn eval(&self, time: f64) -> Vector2<f64> {
        match self {
            Reference::Paper { w_r, c1, c2, c3, c4, sin_c5, cos_c5 } => {
                // sin(x + c5) = sin x cos c5 + cos x sin c5: two sin_cos instead of four sin
                let (sa, ca) = (w_r * time).sin_cos();
                let (sb, cb) = (1.5 * w_r * time).sin_cos();
                Vector2::new(
                    c1 * sa + c2 + c4 * sb,
                    c1 * (sa * cos_c5 + ca * sin_c5) + c3 + c4 * (sb * cos_c5 + cb * sin_c5),
                )
            }
            Reference::Constant(v) => *v,
            Reference::Sinusoids { offset, terms } => {
                let mut r = *offset;
                for k in terms {
                    r[0] += k.amplitude[0] * (k.omega * time + k.phase[0]).sin();
                    r[1] += k.amplitude[1] * (k.omega * time + k.phase[1]).sin();
                }
                r
            }
            Reference::Sampled { t, values } => {
                let n = t.len();
                if time <= t[0] {
                    return Vector2::from(values[0]);
                }
                if time >= t[n - 1] {
                    return Vector2::from(values[n - 1]);
                }
                let j = t.partition_point(|&tj| tj <= time); // t[j-1] <= time < t[j]
                let w = (time - t[j - 1]) / (t[j] - t[j - 1]);
                let (a, b) = (values[j - 1], values[j]);
                Vector2::new(a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]))
            }
        }
    }
}

/// Reference model (18) in state form: yddot_cd = lambda_c^2 (r - y_cd) - 2 lambda_c ydot_cd.
#[inline]
pub fn reference_model(lambda_c: f64, y_cd: &Vector2<f64>, ydot_cd: &Vector2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    lambda_c * lambda_c * (r - y_cd) - 2.0 * lambda_c * ydot_cd
}

/// Partials of (18)'s yddot_cd: (d/dy_cd, d/dydot_cd) = (-lambda_c^2, -2 lambda_c), times I.
#[inline]
pub fn reference_model_partials(lambda_c: f64) -> (f64, f64) {
    (-lambda_c * lambda_c, -2.0 * lambda_c)
}
