//! Dormand-Prince 5(4) (Dormand and Prince 1980), FSAL, with Shampine's quartic dense output: the
//! pair, the error weights and the dense output of scipy's RK45.

use super::erk::{err_norm_weights, integrator_for, Erk, ErkRun, Tableau};
use nalgebra::SVector;

#[derive(Debug, Clone, Copy)]
pub struct DormandPrince54;

/// Adaptive Dormand-Prince 5(4).
pub type Dopri5 = Erk<DormandPrince54>;
/// A Dormand-Prince 5(4) run in progress (7 stage slots, no dense-output work vectors).
pub type Dopri5Run<const N: usize> = ErkRun<DormandPrince54, N, 7, 0>;

const E: [f64; 7] = [
    -71.0 / 57600.0,
    0.0,
    71.0 / 16695.0,
    -71.0 / 1920.0,
    17253.0 / 339200.0,
    -22.0 / 525.0,
    1.0 / 40.0,
];
const P: [[f64; 4]; 7] = [
    [
        1.0,
        -8048581381.0 / 2820520608.0,
        8663915743.0 / 2820520608.0,
        -12715105075.0 / 11282082432.0,
    ],
    [0.0, 0.0, 0.0, 0.0],
    [
        0.0,
        131558114200.0 / 32700410799.0,
        -68118460800.0 / 10900136933.0,
        87487479700.0 / 32700410799.0,
    ],
    [
        0.0,
        -1754552775.0 / 470086768.0,
        14199869525.0 / 1410260304.0,
        -10690763975.0 / 1880347072.0,
    ],
    [
        0.0,
        127303824393.0 / 49829197408.0,
        -318862633887.0 / 49829197408.0,
        701980252875.0 / 199316789632.0,
    ],
    [
        0.0,
        -282668133.0 / 205662961.0,
        2019193451.0 / 616988883.0,
        -1453857185.0 / 822651844.0,
    ],
    [
        0.0,
        40617522.0 / 29380423.0,
        -110615467.0 / 29380423.0,
        69997945.0 / 29380423.0,
    ],
];
const B: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];

impl Tableau<7, 0> for DormandPrince54 {
    const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    const A: [[f64; 7]; 7] = [
        [0.0; 7],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
            0.0,
        ],
        B,
    ];
    const B: [f64; 7] = B;
    const ERR_EXP: f64 = 1.0 / 5.0;

    #[inline]
    fn err_norm<const N: usize>(k: &[SVector<f64, N>; 7], h: f64, scale: &SVector<f64, N>) -> f64 {
        err_norm_weights(&E, k, h, scale)
    }

    #[inline]
    fn dense<const N: usize>(
        theta: f64,
        h: f64,
        x: &SVector<f64, N>,
        k: &[SVector<f64, N>; 7],
        _work: &[SVector<f64, N>; 0],
    ) -> SVector<f64, N> {
        let p = [
            theta,
            theta * theta,
            theta * theta * theta,
            theta * theta * theta * theta,
        ];
        let mut acc = SVector::<f64, N>::zeros();
        for (j, kj) in k.iter().enumerate() {
            let w = P[j][0] * p[0] + P[j][1] * p[1] + P[j][2] * p[2] + P[j][3] * p[3];
            if w != 0.0 {
                acc += w * kj;
            }
        }
        x + h * acc
    }
}

integrator_for!(DormandPrince54, 7, 0);
