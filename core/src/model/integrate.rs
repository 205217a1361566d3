//! Integrators: fixed-step RK4 for the control loop, adaptive Dormand–Prince 5(4) for accuracy checks.

use super::dynamics::derivative;
use super::params::Params;
use super::State;

/// x + h·k (the RK stages of the plant and of the model-based observers).
#[inline]
pub(crate) fn axpy(x: &State, h: f64, k: &State) -> State {
    [
        x[0] + h * k[0],
        x[1] + h * k[1],
        x[2] + h * k[2],
        x[3] + h * k[3],
    ]
}

/// One classical RK4 step with the input held constant (zero-order hold) over `h`.
#[inline]
pub fn rk4_step(p: &Params, x: &State, u: f64, tau_d: [f64; 2], h: f64) -> State {
    let k1 = derivative(p, x, u, tau_d);
    let k2 = derivative(p, &axpy(x, 0.5 * h, &k1), u, tau_d);
    let k3 = derivative(p, &axpy(x, 0.5 * h, &k2), u, tau_d);
    let k4 = derivative(p, &axpy(x, h, &k3), u, tau_d);
    let mut out = *x;
    for i in 0..4 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

/// Statistics of an adaptive integration.
#[derive(Debug, Clone, Copy, Default)]
pub struct AdaptiveStats {
    pub accepted: usize,
    pub rejected: usize,
}

/// Integrates from `x0` over `[0, t_end]` with constant input, Dormand–Prince 5(4) with
/// error control on the mixed absolute/relative tolerance `tol`.
pub fn integrate_adaptive(
    p: &Params,
    x0: &State,
    u: f64,
    tau_d: [f64; 2],
    t_end: f64,
    tol: f64,
) -> (State, AdaptiveStats) {
    const C: [[f64; 6]; 6] = [
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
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
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    const B5: [f64; 7] = [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
        0.0,
    ];
    const B4: [f64; 7] = [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ];
    let f = |x: &State| derivative(p, x, u, tau_d);
    let mut x = *x0;
    let mut t = 0.0;
    let mut h = 1e-3_f64.min(t_end);
    let mut stats = AdaptiveStats::default();
    while t < t_end {
        if t + h > t_end {
            h = t_end - t;
        }
        let mut k = [[0.0; 4]; 7];
        k[0] = f(&x);
        for s in 0..6 {
            let mut xs = x;
            for (j, kj) in k.iter().enumerate().take(s + 1) {
                for i in 0..4 {
                    xs[i] += h * C[s][j] * kj[i];
                }
            }
            k[s + 1] = f(&xs);
        }
        let mut x5 = x;
        let mut err: f64 = 0.0;
        for i in 0..4 {
            let mut d5 = 0.0;
            let mut d4 = 0.0;
            for s in 0..7 {
                d5 += B5[s] * k[s][i];
                d4 += B4[s] * k[s][i];
            }
            x5[i] += h * d5;
            let scale = tol * (1.0 + x[i].abs().max(x5[i].abs()));
            err = err.max((h * (d5 - d4)).abs() / scale);
        }
        if err <= 1.0 {
            t += h;
            x = x5;
            stats.accepted += 1;
        } else {
            stats.rejected += 1;
        }
        let factor = if err == 0.0 {
            5.0
        } else {
            (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
        };
        h *= factor;
    }
    (x, stats)
}
