//! Small dense linear algebra the core needs on top of nalgebra: matrix exponential and the
//! discrete algebraic Riccati equation.

use nalgebra::{SMatrix, SVector};

/// Matrix exponential by scaling and squaring with a 14-term Taylor series (accurate to
/// rounding for the well-scaled matrices of ZOH discretization).
pub fn expm<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let norm = m.abs().row_sum().max();
    let mut squarings = 0;
    let mut scaled = *m;
    if norm > 0.5 {
        squarings = (norm / 0.5).log2().ceil() as i32;
        scaled /= 2f64.powi(squarings);
    }
    let mut result = SMatrix::<f64, N, N>::identity();
    let mut term = SMatrix::<f64, N, N>::identity();
    for k in 1..=14 {
        term = term * scaled / k as f64;
        result += term;
    }
    for _ in 0..squarings {
        result = result * result;
    }
    result
}

/// Error of a Riccati solve.
#[derive(Debug, Clone, PartialEq)]
pub enum RiccatiError {
    Singular,
    NoConvergence { iterations: usize, residual: f64 },
}

impl std::fmt::Display for RiccatiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Singular => write!(f, "singular matrix in the Riccati doubling iteration"),
            Self::NoConvergence { iterations, residual } => write!(
                f,
                "Riccati iteration did not converge after {iterations} steps (relative change {residual:.2e}); is (A,B) stabilizable?"
            ),
        }
    }
}

/// Solves the DARE `P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q` for a single input by the
/// structure-preserving doubling algorithm (quadratic convergence even when the closed-loop
/// poles sit close to the unit circle, as they do at Ts = 0.5 ms).
pub fn dare<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
    q: &SMatrix<f64, N, N>,
    r: f64,
) -> Result<SMatrix<f64, N, N>, RiccatiError> {
    let id = SMatrix::<f64, N, N>::identity();
    let mut ak = *a;
    let mut gk = b * b.transpose() / r;
    let mut hk = *q;
    const ITERATIONS: usize = 200;
    let mut change = f64::INFINITY;
    for _ in 0..ITERATIONS {
        let w = (id + gk * hk).try_inverse().ok_or(RiccatiError::Singular)?;
        let a_next = ak * w * ak;
        let g_next = gk + ak * w * gk * ak.transpose();
        let h_next = hk + ak.transpose() * hk * w * ak;
        change = (h_next - hk).norm() / h_next.norm().max(1e-300);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change < 1e-14 {
            return Ok((hk + hk.transpose()) * 0.5);
        }
    }
    Err(RiccatiError::NoConvergence {
        iterations: ITERATIONS,
        residual: change,
    })
}

/// State-feedback gain `K = (R + BᵀPB)⁻¹ BᵀPA` (control `u = −K x`).
pub fn lqr_gain<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    r: f64,
) -> nalgebra::SMatrix<f64, 1, N> {
    let denom = r + (b.transpose() * p * b)[(0, 0)];
    (b.transpose() * p * a) / denom
}
