//! State layouts: the paper controller's 22 states and the continuous loop's 26 (the arm's q, qdot,
//! then the controller's). `STATE_LAYOUT` is part of the Python contract.

use nalgebra::{SVector, Vector2};

/// Offsets in the controller state.
pub mod cidx {
    pub const A_HAT: usize = 0;
    pub const X_R: usize = 5;
    pub const ZETA_Y: usize = 7;
    pub const ZETA_V: usize = 9;
    pub const OMEGA_F: usize = 11;
    pub const THETA_1: usize = 13;
    pub const THETA_2: usize = 16;
    pub const Y_CD: usize = 18;
    pub const YDOT_CD: usize = 20;
    pub const N: usize = 22;
}
pub const N_CTRL: usize = cidx::N;
pub type CtrlState = SVector<f64, N_CTRL>;

/// Offsets in the closed-loop state: the arm's (q, qdot) followed by the controller state ([`cidx`]).
pub mod idx {
    use super::cidx;
    pub const Q: usize = 0;
    pub const QDOT: usize = 2;
    const C: usize = 4;
    pub const A_HAT: usize = C + cidx::A_HAT;
    pub const X_R: usize = C + cidx::X_R;
    pub const ZETA_Y: usize = C + cidx::ZETA_Y;
    pub const ZETA_V: usize = C + cidx::ZETA_V;
    pub const OMEGA_F: usize = C + cidx::OMEGA_F;
    pub const THETA_1: usize = C + cidx::THETA_1;
    pub const THETA_2: usize = C + cidx::THETA_2;
    pub const Y_CD: usize = C + cidx::Y_CD;
    pub const YDOT_CD: usize = C + cidx::YDOT_CD;
    pub const N: usize = C + super::N_CTRL;
}
pub const N_STATE: usize = idx::N;
pub type State = SVector<f64, N_STATE>;

/// Named layout of the closed-loop state: (name, offset, length).
pub const STATE_LAYOUT: [(&str, usize, usize); 11] = [
    ("q", idx::Q, 2),
    ("qdot", idx::QDOT, 2),
    ("a_hat", idx::A_HAT, 5),
    ("x_r", idx::X_R, 2),
    ("zeta_y", idx::ZETA_Y, 2),
    ("zeta_v", idx::ZETA_V, 2),
    ("omega_f", idx::OMEGA_F, 2),
    ("theta_1", idx::THETA_1, 3),
    ("theta_2", idx::THETA_2, 2),
    ("y_cd", idx::Y_CD, 2),
    ("ydot_cd", idx::YDOT_CD, 2),
];

/// The closed-loop state of (q, qdot) and a controller state: the one place the layout is joined.
#[inline]
pub fn join(q: &[f64; 2], qdot: &[f64; 2], xc: &[f64; N_CTRL]) -> [f64; N_STATE] {
    let mut x = [0.0; N_STATE];
    x[idx::Q..idx::Q + 2].copy_from_slice(q);
    x[idx::QDOT..idx::QDOT + 2].copy_from_slice(qdot);
    x[idx::A_HAT..].copy_from_slice(xc);
    x
}

/// x[i..i+2] of a state vector.
#[inline]
pub(crate) fn v2<const N: usize>(x: &SVector<f64, N>, i: usize) -> Vector2<f64> {
    Vector2::new(x[i], x[i + 1])
}
/// x[i..i+len] = v.
#[inline]
pub(crate) fn put<const N: usize>(x: &mut SVector<f64, N>, i: usize, v: &[f64]) {
    x.as_mut_slice()[i..i + v.len()].copy_from_slice(v);
}

/// Partials of R quantities with respect to the closed-loop state (one column per state, `idx`).
pub type Rows<const R: usize> = nalgebra::SMatrix<f64, R, N_STATE>;

/// m[:, col..col + C] += b: a block of partials with respect to the states col..col + C.
#[inline]
pub(crate) fn add_cols<const R: usize, const C: usize>(m: &mut Rows<R>, col: usize, b: &nalgebra::SMatrix<f64, R, C>) {
    for (mj, bj) in m.data.0[col..col + C].iter_mut().zip(b.data.0.iter()) {
        for (x, y) in mj.iter_mut().zip(bj) {
            *x += y;
        }
    }
}

/// Rows row..row + R of the loop's Jacobian `jac` = b (plain loops: nalgebra's strided view
/// copies are several times slower at these shapes).
#[inline]
pub(crate) fn set_rows<const R: usize>(jac: &mut nalgebra::SMatrix<f64, N_STATE, N_STATE>, row: usize, b: &Rows<R>) {
    for (jj, bj) in jac.data.0.iter_mut().zip(b.data.0.iter()) {
        jj[row..row + R].copy_from_slice(bj);
    }
}

/// a b for partials b with respect to the loop state: a plain loop over the columns (nalgebra's
/// generic product is several times slower at these shapes).
#[inline]
pub(crate) fn mul_rows<const R: usize, const K: usize>(a: &nalgebra::SMatrix<f64, R, K>, b: &Rows<K>) -> Rows<R> {
    let mut out = Rows::<R>::zeros();
    for (o, bj) in out.data.0.iter_mut().zip(b.data.0.iter()) {
        for (k, bkj) in bj.iter().enumerate() {
            for (i, oi) in o.iter_mut().enumerate() {
                *oi += a[(i, k)] * bkj;
            }
        }
    }
    out
}
