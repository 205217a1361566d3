//! Pieces of the multiple-shooting OCP shared by the NMPC ([`super::nmpc`]) and the throw
//! design's trajectory optimization (`design::trajopt`): the rate-augmented state, the
//! shooting map of one interval with its exact RK4 sensitivities, and the QP solver choice.

use super::clarabel_qp::ClarabelQp;
use super::config::QpSolverKind;
use super::qp::QpSolver;
use super::riccati::{IpmSettings, RiccatiIpm};
use crate::model::derivatives::rk4_step_sens;
use crate::model::Params;
use nalgebra::{SMatrix, SVector};

/// Augmented state `[φ1, φ̇1, φ2, φ̇2, u]` (u = the torque applied over the previous interval).
pub type AugState = [f64; 5];

/// Shooting map of one interval of length `h` and its sensitivities ∂z⁺/∂z (5×5), ∂z⁺/∂w (5):
/// the torque `u⁺ = z[4] + h·w` is held constant over the interval, which is integrated by
/// `substeps` RK4 steps of `h / substeps` (1 for the NMPC; the throw optimization uses an
/// interval of several controller samples so that the result replays exactly at Ts).
pub fn shoot(
    p: &Params,
    z: &AugState,
    w: f64,
    h: f64,
    substeps: usize,
) -> (AugState, SMatrix<f64, 5, 5>, SVector<f64, 5>) {
    let u = z[4] + h * w;
    let m = substeps.max(1);
    let dt = h / m as f64;
    let mut x = [z[0], z[1], z[2], z[3]];
    // dx/dx0 (4×4) and dx/du (4), composed over the substeps.
    let mut dx = SMatrix::<f64, 4, 4>::identity();
    let mut du = SVector::<f64, 4>::zeros();
    for _ in 0..m {
        let s = rk4_step_sens(p, &x, u, dt);
        let sa = SMatrix::<f64, 4, 4>::from_fn(|i, c| s.a[i][c]);
        let sb = SVector::<f64, 4>::from_column_slice(&s.b);
        dx = sa * dx;
        du = sa * du + sb;
        x = s.x;
    }
    let mut a = SMatrix::<f64, 5, 5>::zeros();
    let mut b = SVector::<f64, 5>::zeros();
    for i in 0..4 {
        for c in 0..4 {
            a[(i, c)] = dx[(i, c)];
        }
        a[(i, 4)] = du[i];
        b[i] = h * du[i];
    }
    a[(4, 4)] = 1.0;
    b[4] = h;
    ([x[0], x[1], x[2], x[3], u], a, b)
}

/// The QP solver of an OCP over `horizon` intervals.
pub fn qp_solver(kind: QpSolverKind, horizon: usize) -> Box<dyn QpSolver<5, 1>> {
    match kind {
        QpSolverKind::Riccati => Box::new(RiccatiIpm::<5, 1>::new(horizon, IpmSettings::default())),
        QpSolverKind::Clarabel => Box::new(ClarabelQp::<5, 1>::new()),
    }
}
