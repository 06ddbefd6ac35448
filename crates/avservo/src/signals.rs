//! The recorded output signals, named once: one table gives `SIGNAL_LAYOUT` (the Python contract:
//! names, order, widths), `N_SIGNALS`, and [`Signals`], the row both loops fill and pack.

use nalgebra::SVector;

macro_rules! signal_table {
    ($($name:ident: $w:literal),* $(,)?) => {
        /// Recorded output signals, one row per output time: (name, width).
        pub const SIGNAL_LAYOUT: [(&str, usize); [$(stringify!($name)),*].len()] = [$((stringify!($name), $w)),*];

        /// One output row by name (SIGNAL_LAYOUT); [`Signals::pack`] writes it in layout order.
        #[allow(non_snake_case)]
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct Signals {
            $(pub $name: [f64; $w],)*
        }

        impl Signals {
            /// The row in SIGNAL_LAYOUT order.
            #[inline]
            pub fn pack(&self, row: &mut [f64; N_SIGNALS]) {
                let mut k = 0;
                $(
                    row[k..k + $w].copy_from_slice(&self.$name);
                    k += $w;
                )*
                debug_assert_eq!(k, N_SIGNALS);
            }
        }
    };
}

signal_table! {
    q: 2,
    qdot: 2,
    y: 2,
    y_c: 2,
    y_cd: 2,
    e_c: 2,
    r: 2,
    tau: 2,
    v: 2,
    sigma: 2,
    theta_1: 3,
    theta_2: 2,
    a_hat: 5,
    V_r: 1,
    x_r: 2,
    omega_f: 2,
    y_c_meas: 2,
}

/// Values per output row: the sum of the widths in SIGNAL_LAYOUT.
pub const N_SIGNALS: usize = {
    let mut n = 0;
    let mut i = 0;
    while i < SIGNAL_LAYOUT.len() {
        n += SIGNAL_LAYOUT[i].1;
        i += 1;
    }
    n
};

/// The name of the signal that holds value `j` of a row.
pub fn signal_name(j: usize) -> Option<&'static str> {
    let mut at = 0;
    for (name, w) in SIGNAL_LAYOUT {
        if j < at + w {
            return Some(name);
        }
        at += w;
    }
    None
}

/// A vector as a signal's value.
#[inline]
pub fn val<const D: usize>(v: &SVector<f64, D>) -> [f64; D] {
    v.data.0[0]
}

/// Two values of a slice (a part of a state) as a signal's value.
#[inline]
pub fn val2(x: &[f64], at: usize) -> [f64; 2] {
    [x[at], x[at + 1]]
}
