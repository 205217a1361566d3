//! κ_u, κ_r: discrete LQR catch laws at an equilibrium, gains computed from the model.

use crate::linalg::{dare, lqr_gain, RiccatiError};
use crate::model::linearize::{linearize, zoh};
use crate::model::{deviation, Params, State};
use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

/// LQR weights for `J = Σ δxᵀ Q δx + R δu²` with diagonal Q.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrWeights {
    pub q: [f64; 4],
    pub r: f64,
}

impl Default for LqrWeights {
    /// Seed 002: Q = diag(13, 5, 5, 3), R = 1.
    fn default() -> Self {
        Self {
            q: [13.0, 5.0, 5.0, 3.0],
            r: 1.0,
        }
    }
}

/// A designed LQR catch law `u = u_eq − K δx` around `x_eq` (stored in the design file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lqr {
    pub x_eq: State,
    pub u_eq: f64,
    /// Gain row K (u = u_eq − K δx).
    pub k: [f64; 4],
    /// Riccati solution (cost-to-go matrix), row-major; used as terminal cost by tracking throws.
    pub p: [[f64; 4]; 4],
    /// Eigenvalue magnitudes of the discrete closed loop A − BK.
    pub closed_loop_moduli: [f64; 4],
}

#[derive(Debug, Clone, PartialEq)]
pub enum LqrError {
    NotAnEquilibrium { phi1: f64, phi2: f64 },
    Riccati(RiccatiError),
}

impl std::fmt::Display for LqrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotAnEquilibrium { phi1, phi2 } => write!(
                f,
                "[phi1={phi1}, phi2={phi2}] is not an equilibrium: link 2 must be vertical (sin(phi1+phi2)=0)"
            ),
            Self::Riccati(e) => write!(f, "{e}"),
        }
    }
}

impl Lqr {
    /// Linearize at `[φ1, 0, φ2, 0]` (forced equilibria allowed), discretize with ZOH at `ts`,
    /// solve the DARE.
    pub fn design(
        p: &Params,
        phi1: f64,
        phi2: f64,
        ts: f64,
        w: &LqrWeights,
    ) -> Result<Self, LqrError> {
        let lin = linearize(p, phi1, phi2).ok_or(LqrError::NotAnEquilibrium { phi1, phi2 })?;
        let d = zoh(&lin, ts);
        let q = Matrix4::from_diagonal(&Vector4::from(w.q));
        let pm = dare(&d.a, &d.b, &q, w.r).map_err(LqrError::Riccati)?;
        let k = lqr_gain(&d.a, &d.b, &pm, w.r);
        let acl = d.a - d.b * k;
        let eig = acl.complex_eigenvalues();
        let mut moduli = [0.0; 4];
        for (m, e) in moduli.iter_mut().zip(eig.iter()) {
            *m = e.norm();
        }
        let mut p_rows = [[0.0; 4]; 4];
        for (i, row) in p_rows.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = pm[(i, j)];
            }
        }
        Ok(Self {
            x_eq: lin.x_eq,
            u_eq: lin.u_eq,
            k: [k[0], k[1], k[2], k[3]],
            p: p_rows,
            closed_loop_moduli: moduli,
        })
    }

    /// u = u_eq − K (x − x_eq), angles wrapped to the nearest equivalent of the equilibrium.
    #[inline]
    pub fn torque(&self, x: &State) -> f64 {
        let d = deviation(x, &self.x_eq);
        self.u_eq - (self.k[0] * d[0] + self.k[1] * d[1] + self.k[2] * d[2] + self.k[3] * d[3])
    }
}
