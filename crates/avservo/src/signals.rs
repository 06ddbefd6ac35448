//! The recorded output signals, named once: one table gives `SIGNAL_LAYOUT` (the Python contract:
//! names, order, widths), `N_SIGNALS`, and [`Signals`], the row both loops fill and pack. A run
//! records every signal or the subset of a [`Selection`].

use crate::error::AvError;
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

            /// The selected signals of the row, in SIGNAL_LAYOUT order, appended to `out`.
            #[inline]
            pub fn pack_selected(&self, sel: Selection, out: &mut Vec<f64>) {
                let mut i = 0;
                $(
                    if sel.has(i) {
                        out.extend_from_slice(&self.$name);
                    }
                    i += 1;
                )*
                debug_assert_eq!(i, SIGNAL_LAYOUT.len());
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

/// The SIGNAL_LAYOUT index of `name` (a panic, at compile time in a const, if there is none).
pub const fn index(name: &str) -> usize {
    let mut i = 0;
    while i < SIGNAL_LAYOUT.len() {
        let (a, b) = (SIGNAL_LAYOUT[i].0.as_bytes(), name.as_bytes());
        if a.len() == b.len() {
            let mut j = 0;
            while j < a.len() && a[j] == b[j] {
                j += 1;
            }
            if j == a.len() {
                return i;
            }
        }
        i += 1;
    }
    panic!("no such signal")
}

/// The signals a run records: a set of SIGNAL_LAYOUT indices (every signal by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Selection(u32);

const _: () = assert!(SIGNAL_LAYOUT.len() <= 32);

impl Default for Selection {
    fn default() -> Self {
        Selection::ALL
    }
}

impl Selection {
    /// Every signal.
    pub const ALL: Selection = Selection(if SIGNAL_LAYOUT.len() == 32 { u32::MAX } else { (1u32 << SIGNAL_LAYOUT.len()) - 1 });

    /// The signals named, in any order (recorded in SIGNAL_LAYOUT order); an unknown name is an
    /// error naming the valid ones.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Selection, AvError> {
        let mut bits = 0u32;
        for n in names {
            let n = n.as_ref();
            match SIGNAL_LAYOUT.iter().position(|(name, _)| *name == n) {
                Some(i) => bits |= 1 << i,
                None => {
                    let valid: Vec<&str> = SIGNAL_LAYOUT.iter().map(|(name, _)| *name).collect();
                    return Err(AvError::range("signals", format!("{n:?}"), &format!("signal names out of {}", valid.join(", "))));
                }
            }
        }
        Ok(Selection(bits))
    }

    /// The signals named, at compile time (an unknown name fails to compile).
    pub const fn of(names: &[&str]) -> Selection {
        let mut bits = 0u32;
        let mut k = 0;
        while k < names.len() {
            bits |= 1 << index(names[k]);
            k += 1;
        }
        Selection(bits)
    }

    /// True if any signal of `other` is recorded.
    #[inline(always)]
    pub fn intersects(self, other: Selection) -> bool {
        self.0 & other.0 != 0
    }

    /// True if signal `i` (its SIGNAL_LAYOUT index) is recorded.
    #[inline(always)]
    pub fn has(self, i: usize) -> bool {
        self.0 >> i & 1 == 1
    }

    /// True if the signal named `name` is recorded.
    pub fn has_name(self, name: &str) -> bool {
        SIGNAL_LAYOUT.iter().position(|(n, _)| *n == name).is_some_and(|i| self.has(i))
    }

    pub fn is_all(self) -> bool {
        self == Selection::ALL
    }

    /// The recorded signals as (name, width), in SIGNAL_LAYOUT order.
    pub fn layout(self) -> impl Iterator<Item = (&'static str, usize)> {
        SIGNAL_LAYOUT.into_iter().enumerate().filter(move |(i, _)| self.has(*i)).map(|(_, nw)| nw)
    }

    /// Values per recorded row.
    pub fn width(self) -> usize {
        self.layout().map(|(_, w)| w).sum()
    }

    /// The name of the recorded signal that holds value `j` of a recorded row.
    pub fn name_of(self, j: usize) -> Option<&'static str> {
        let mut at = 0;
        for (name, w) in self.layout() {
            if j < at + w {
                return Some(name);
            }
            at += w;
        }
        None
    }
}
