//! "The limit": the whole closed-loop RHS of docs/choices.md (26 states, same layout and
//! equations as `avservo::ClosedLoop::eval`) as one straight block of scalar f64 code: no block
//! structs, no matrices, no allocation. Integrated by the core's own Dopri5/Rk4 through
//! [`OdeSystem`], so a timing difference to `ClosedLoop` is the cost of the core's abstractions.
//!
//! Transcendentals: sin/cos of q1 and q2 (q1 + q2 by the addition formula) and of w_r t and
//! 1.5 w_r t (the phase c5 by the addition formula): 4 sincos per evaluation.
//! Only the paper's reference (48)-(49) is fused; other references are refused.

use avservo::config::{CascadeReading, Config};
use avservo::integrate::OdeSystem;
use avservo::reference::Reference;
use avservo::{ClosedLoop, Divergence, State, N_STATE};

/// Every constant of the loop, resolved once by `ClosedLoop::new`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    l1: f64,
    l2: f64,
    /// true arm parameters a1..a5 (Sec. 6)
    a: [f64; 5],
    /// K_p row-major and y_c0, eq. (1)-(2)
    kp: [f64; 4],
    yc0: [f64; 2],
    /// reference (48)-(49)
    w_r: f64,
    c: [f64; 4],
    /// (sin c5, cos c5)
    sc5: (f64, f64),
    lc: f64,
    l0: f64,
    /// -gamma_i sgn(d_i), eq. (41)
    g1s: f64,
    g2s: f64,
    lambda: f64,
    consistent: bool,
    kd: [f64; 2],
    gam: [f64; 5],
    singular_tol: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum FusedError {
    Config(avservo::AvError),
    /// only Reference::Paper is fused
    Reference,
    /// only the joint-space Slotine-Li law (Sec. 6) is fused
    Motion,
}

impl Fused {
    /// The loop of `cfg` and its initial state x(0) (both from `ClosedLoop`).
    pub fn new(cfg: &Config) -> Result<(Fused, State), FusedError> {
        let cl = ClosedLoop::new(cfg).map_err(FusedError::Config)?;
        let x0 = cl.initial_state(cfg);
        Ok((Fused::from_loop(&cl)?, x0))
    }

    pub fn from_loop(cl: &ClosedLoop) -> Result<Fused, FusedError> {
        let (w_r, c, sc5) = match cl.controller.reference {
            Reference::Paper { w_r, c1, c2, c3, c4, sin_c5, cos_c5 } => (w_r, [c1, c2, c3, c4], (sin_c5, cos_c5)),
            _ => return Err(FusedError::Reference),
        };
        if cl.controller.slotine_li.space != avservo::config::MotionSpace::Joint {
            return Err(FusedError::Motion);
        }
        let kp = cl.camera.k_p;
        let vs = &cl.controller.visual_servo;
        let sl = &cl.controller.slotine_li;
        Ok(Fused {
            l1: cl.arm.l1,
            l2: cl.arm.l2,
            a: [cl.arm.a[0], cl.arm.a[1], cl.arm.a[2], cl.arm.a[3], cl.arm.a[4]],
            kp: [kp[(0, 0)], kp[(0, 1)], kp[(1, 0)], kp[(1, 1)]],
            yc0: [cl.camera.y_c0[0], cl.camera.y_c0[1]],
            w_r,
            c,
            sc5,
            lc: vs.lambda_c,
            l0: vs.lambda_0,
            g1s: -vs.gamma[0] * vs.sgn_d[0],
            g2s: -vs.gamma[1] * vs.sgn_d[1],
            lambda: cl.controller.cascade.lambda,
            consistent: cl.controller.cascade.reading == CascadeReading::Consistent,
            kd: [sl.k_d[0], sl.k_d[1]],
            gam: [sl.gamma[0], sl.gamma[1], sl.gamma[2], sl.gamma[3], sl.gamma[4]],
            singular_tol: cl.singular_tol,
        })
    }

    /// dx = f(t, x), written into a plain array (state layout: avservo::STATE_LAYOUT).
    #[inline]
    pub fn rhs_array(&self, t: f64, x: &[f64; N_STATE], dx: &mut [f64; N_STATE]) {
        let (l1, l2, a, lc, l0) = (self.l1, self.l2, &self.a, self.lc, self.l0);
        let (q1, q2, w1, w2) = (x[0], x[1], x[2], x[3]);
        let (xr1, xr2) = (x[9], x[10]);
        let (zy1, zy2, zv1, zv2, of1, of2) = (x[11], x[12], x[13], x[14], x[15], x[16]);
        let (t11, t12, t13, t21, t22) = (x[17], x[18], x[19], x[20], x[21]);
        let (ycd1, ycd2, ydcd1, ydcd2) = (x[22], x[23], x[24], x[25]);

        // kinematics (46)-(47): y, J, Jdot; camera (1): y_c = K_p y + y_c0
        let (s1, c1) = q1.sin_cos();
        let (s2, c2) = q2.sin_cos();
        let (s12, c12) = (s1 * c2 + c1 * s2, c1 * c2 - s1 * s2);
        let w12 = w1 + w2;
        let (p1, p2) = (l1 * c1, l1 * s1);
        let (u1, u2) = (l2 * c12, l2 * s12);
        let (y1, y2) = (p1 + u1, p2 + u2);
        // J = [-y2, -u2; y1, u1], Jdot = [-p1 w1 - u1 w12, -u1 w12; -p2 w1 - u2 w12, -u2 w12]
        let (j11, j12, j21, j22) = (-y2, -u2, y1, u1);
        let (jd12, jd22) = (-u1 * w12, -u2 * w12);
        let (jd11, jd21) = (-p1 * w1 + jd12, -p2 * w1 + jd22);
        let yc1 = self.kp[0] * y1 + self.kp[1] * y2 + self.yc0[0];
        let yc2 = self.kp[2] * y1 + self.kp[3] * y2 + self.yc0[1];

        // reference (48)-(49) and reference model (18)
        // sin(x + c5) = sin x cos c5 + cos x sin c5
        let (sa, ca) = (self.w_r * t).sin_cos();
        let (sb, cb) = (1.5 * self.w_r * t).sin_cos();
        let (c, (s5, c5)) = (&self.c, self.sc5);
        let r1 = c[0] * sa + c[1] + c[3] * sb;
        let r2 = c[0] * (sa * c5 + ca * s5) + c[2] + c[3] * (sb * c5 + cb * s5);
        let lc2 = lc * lc;
        let yddcd1 = lc2 * (r1 - ycd1) - 2.0 * lc * ydcd1;
        let yddcd2 = lc2 * (r2 - ycd2) - 2.0 * lc * ydcd2;
        let (ec1, ec2) = (yc1 - ycd1, yc2 - ycd2);

        // visual servo (24), (39)-(43), (28)
        let kz = 2.0 * lc * l0 * l0;
        let ky = lc2 + 2.0 * lc * l0;
        let om1 = kz * zy1 - ky * yc1 + lc2 * r1;
        let om2 = kz * zy2 - ky * yc2 + lc2 * r2;
        let vhf2 = t21 * of1 + t22 * of2;
        let e2 = self.g2s * ec2;
        let (dt21, dt22) = (e2 * of1, e2 * of2);
        let vh2 = dt21 * of1 + dt22 * of2 + (t21 * om1 + t22 * om2);
        let e1 = self.g1s * ec1;
        let (dt11, dt12, dt13) = (e1 * of1, e1 * of2, e1 * vhf2);
        let vh1 = dt11 * of1 + dt12 * of2 + dt13 * vhf2 + (t11 * om1 + t12 * om2 + t13 * vh2);
        let v1 = vh1 - 2.0 * lc * zv1;
        let v2 = vh2 - 2.0 * lc * zv2;

        // cascade (14), (16), joint-space form: qdot_r = J^-1 x_r, qddot_r = J^-1 (dx_r - Jdot qdot_r)
        let ij = 1.0 / (j11 * j22 - j12 * j21);
        let qr1 = (j22 * xr1 - j12 * xr2) * ij;
        let qr2 = (j11 * xr2 - j21 * xr1) * ij;
        let (sg1, sg2) = (w1 - qr1, w2 - qr2);
        let (dxr1, dxr2) = if self.consistent {
            (v1 + self.lambda * (j11 * sg1 + j12 * sg2), v2 + self.lambda * (j21 * sg1 + j22 * sg2))
        } else {
            (v1 + self.lambda * sg1, v2 + self.lambda * sg2)
        };
        let b1 = dxr1 - (jd11 * qr1 + jd12 * qr2);
        let b2 = dxr2 - (jd21 * qr1 + jd22 * qr2);
        let qrr1 = (j22 * b1 - j12 * b2) * ij;
        let qrr2 = (j11 * b2 - j21 * b1) * ij;

        // Slotine-Li (9)-(10) with the regressor Y(q, qdot, qdot_r, qddot_r)
        let y02 = c2 * (2.0 * qrr1 + qrr2) - s2 * (w2 * qr1 + w12 * qr2);
        let y12 = c2 * qrr1 + s2 * w1 * qr1;
        let y13 = qrr1 + qrr2;
        let ah = &x[4..9];
        let tau1 = qrr1 * ah[0] + y02 * ah[1] + qrr2 * ah[2] + s1 * ah[3] + s12 * ah[4] - self.kd[0] * sg1;
        let tau2 = y12 * ah[1] + y13 * ah[2] + s12 * ah[4] - self.kd[1] * sg2;
        let g = &self.gam;
        dx[4] = -g[0] * (qrr1 * sg1);
        dx[5] = -g[1] * (y02 * sg1 + y12 * sg2);
        dx[6] = -g[2] * (qrr2 * sg1 + y13 * sg2);
        dx[7] = -g[3] * (s1 * sg1);
        dx[8] = -g[4] * (s12 * (sg1 + sg2));

        // arm (3): M qddot = tau - C qdot - g, true a
        let m11 = a[0] + 2.0 * a[1] * c2;
        let m12 = a[2] + a[1] * c2;
        let m22 = a[2];
        let h = a[1] * s2;
        let g2 = a[4] * s12;
        let f1 = tau1 + h * (w2 * w1 + w12 * w2) - (a[3] * s1 + g2);
        let f2 = tau2 - h * w1 * w1 - g2;
        let im = 1.0 / (m11 * m22 - m12 * m12);

        dx[0] = w1;
        dx[1] = w2;
        dx[2] = (m22 * f1 - m12 * f2) * im;
        dx[3] = (m11 * f2 - m12 * f1) * im;
        dx[9] = dxr1;
        dx[10] = dxr2;
        dx[11] = -l0 * zy1 + yc1;
        dx[12] = -l0 * zy2 + yc2;
        dx[13] = -l0 * zv1 + v1;
        dx[14] = -l0 * zv2 + v2;
        dx[15] = -lc * of1 + om1;
        dx[16] = -lc * of2 + om2;
        dx[17] = dt11;
        dx[18] = dt12;
        dx[19] = dt13;
        dx[20] = dt21;
        dx[21] = dt22;
        dx[22] = ydcd1;
        dx[23] = ydcd2;
        dx[24] = yddcd1;
        dx[25] = yddcd2;
    }
}

impl OdeSystem<N_STATE> for Fused {
    #[inline]
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        self.rhs_array(t, &x.data.0[0], &mut dx.data.0[0]);
    }

    /// Same stop rule as ClosedLoop::check.
    fn check(&self, _t: f64, x: &State) -> Option<Divergence> {
        if x.iter().any(|v| !v.is_finite()) {
            return Some(Divergence::NonFinite);
        }
        let s2 = x[1].sin();
        if s2.abs() < self.singular_tol {
            return Some(Divergence::SingularJacobian { sin_q2: s2 });
        }
        None
    }
}
