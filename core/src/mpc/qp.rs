//! The stage-structured QP of multiple shooting and the solver trait every QP goes through.
//!
//! ```text
//! min  Σ_{k=0}^{N} ½ [x_k; u_k]ᵀ [[Q_k, S_kᵀ], [S_k, R_k]] [x_k; u_k] + q_kᵀ x_k + r_kᵀ u_k
//! s.t. x_{k+1} = A_k x_k + B_k u_k + c_k            k = 0 … N−1
//!      x_0 = x0                                      (if given: initial value embedding)
//!      x_lb,k ≤ x_k ≤ x_ub,k,  u_lb,k ≤ u_k ≤ u_ub,k   (±∞ for no bound)
//! ```
//! Stage N has no input: its `S, R, r, A, B, c` and input bounds are ignored.

use nalgebra::{SMatrix, SVector};

/// Data of one stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage<const NX: usize, const NU: usize> {
    pub q_xx: SMatrix<f64, NX, NX>,
    pub s_ux: SMatrix<f64, NU, NX>,
    pub r_uu: SMatrix<f64, NU, NU>,
    pub q: SVector<f64, NX>,
    pub r: SVector<f64, NU>,
    pub a: SMatrix<f64, NX, NX>,
    pub b: SMatrix<f64, NX, NU>,
    pub c: SVector<f64, NX>,
    pub x_lb: SVector<f64, NX>,
    pub x_ub: SVector<f64, NX>,
    pub u_lb: SVector<f64, NU>,
    pub u_ub: SVector<f64, NU>,
}

impl<const NX: usize, const NU: usize> Default for Stage<NX, NU> {
    fn default() -> Self {
        Self {
            q_xx: SMatrix::zeros(),
            s_ux: SMatrix::zeros(),
            r_uu: SMatrix::zeros(),
            q: SVector::zeros(),
            r: SVector::zeros(),
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
            c: SVector::zeros(),
            x_lb: SVector::repeat(f64::NEG_INFINITY),
            x_ub: SVector::repeat(f64::INFINITY),
            u_lb: SVector::repeat(f64::NEG_INFINITY),
            u_ub: SVector::repeat(f64::INFINITY),
        }
    }
}

/// A QP over `stages.len() = N + 1` stages.
#[derive(Debug, Clone, PartialEq)]
pub struct StageQp<const NX: usize, const NU: usize> {
    pub stages: Vec<Stage<NX, NU>>,
    /// Fixed initial state (MPC) or `None` (free, e.g. MHE with an arrival cost).
    pub x0: Option<SVector<f64, NX>>,
}

impl<const NX: usize, const NU: usize> StageQp<NX, NU> {
    pub fn new(horizon: usize) -> Self {
        Self {
            stages: vec![Stage::default(); horizon + 1],
            x0: None,
        }
    }

    /// Number of intervals N.
    pub fn horizon(&self) -> usize {
        self.stages.len().saturating_sub(1)
    }

    /// Objective value at a point.
    pub fn objective(&self, sol: &QpSolution<NX, NU>) -> f64 {
        let n = self.horizon();
        let mut v = 0.0;
        for (k, st) in self.stages.iter().enumerate() {
            let x = &sol.x[k];
            v += 0.5 * x.dot(&(st.q_xx * x)) + st.q.dot(x);
            if k < n {
                let u = &sol.u[k];
                v += 0.5 * u.dot(&(st.r_uu * u)) + u.dot(&(st.s_ux * x)) + st.r.dot(u);
            }
        }
        v
    }

    /// Largest violation of the dynamics, the initial value and the bounds at a point.
    pub fn max_violation(&self, sol: &QpSolution<NX, NU>) -> f64 {
        let n = self.horizon();
        let mut worst: f64 = 0.0;
        if let Some(x0) = &self.x0 {
            worst = worst.max((sol.x[0] - x0).amax());
        }
        for (k, st) in self.stages.iter().enumerate() {
            let x = &sol.x[k];
            for i in 0..NX {
                worst = worst.max(st.x_lb[i] - x[i]).max(x[i] - st.x_ub[i]);
            }
            if k < n {
                let u = &sol.u[k];
                for i in 0..NU {
                    worst = worst.max(st.u_lb[i] - u[i]).max(u[i] - st.u_ub[i]);
                }
                let defect = st.a * x + st.b * u + st.c - sol.x[k + 1];
                worst = worst.max(defect.amax());
            }
        }
        worst
    }
}

/// Primal solution of a [`StageQp`].
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution<const NX: usize, const NU: usize> {
    pub x: Vec<SVector<f64, NX>>,
    /// `u.len() = N` (no input at the last stage).
    pub u: Vec<SVector<f64, NU>>,
}

impl<const NX: usize, const NU: usize> QpSolution<NX, NU> {
    pub fn new(horizon: usize) -> Self {
        Self {
            x: vec![SVector::zeros(); horizon + 1],
            u: vec![SVector::zeros(); horizon],
        }
    }
}

/// Statistics of a successful solve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QpStats {
    pub iterations: usize,
}

/// Why a QP was not solved. The caller keeps its previous (shifted) plan.
#[derive(Debug, Clone, PartialEq)]
pub enum QpError {
    /// Data sizes do not fit the solver or each other.
    Dimensions(String),
    /// Non-finite data in the QP.
    NonFiniteData,
    /// A bound with lower > upper.
    InconsistentBounds { stage: usize },
    /// The iteration limit was reached.
    MaxIterations { iterations: usize },
    /// The solver reports (primal or dual) infeasibility.
    Infeasible(String),
    /// Factorization failure or another numerical breakdown.
    Numerical(String),
}

impl std::fmt::Display for QpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Dimensions(s) => write!(f, "QP dimensions: {s}"),
            Self::NonFiniteData => write!(f, "QP data not finite"),
            Self::InconsistentBounds { stage } => {
                write!(f, "QP bounds lower > upper at stage {stage}")
            }
            Self::MaxIterations { iterations } => {
                write!(f, "QP not solved within {iterations} iterations")
            }
            Self::Infeasible(s) => write!(f, "QP infeasible: {s}"),
            Self::Numerical(s) => write!(f, "QP numerical failure: {s}"),
        }
    }
}

impl std::error::Error for QpError {}

/// A QP solver for [`StageQp`]. Implementations: [`super::riccati::RiccatiIpm`] (structure
/// exploiting, allocation-free after construction) and [`super::clarabel_qp::ClarabelQp`]
/// (reference). On `Err`, `sol` is left unspecified but finite.
pub trait QpSolver<const NX: usize, const NU: usize>: Send {
    fn name(&self) -> &'static str;
    fn solve(
        &mut self,
        qp: &StageQp<NX, NU>,
        sol: &mut QpSolution<NX, NU>,
    ) -> Result<QpStats, QpError>;
}

/// Checks the data every solver relies on: sizes, finiteness, consistent bounds.
pub fn check_qp<const NX: usize, const NU: usize>(
    qp: &StageQp<NX, NU>,
    sol: &QpSolution<NX, NU>,
) -> Result<(), QpError> {
    let n = qp.horizon();
    if qp.stages.is_empty() || sol.x.len() != n + 1 || sol.u.len() != n {
        return Err(QpError::Dimensions(format!(
            "{} stages, solution with {} states and {} inputs",
            qp.stages.len(),
            sol.x.len(),
            sol.u.len()
        )));
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let no_nan = |v: &[f64]| v.iter().all(|x| !x.is_nan());
    if let Some(x0) = &qp.x0 {
        if !finite(x0.as_slice()) {
            return Err(QpError::NonFiniteData);
        }
    }
    for (k, st) in qp.stages.iter().enumerate() {
        let ok = finite(st.q_xx.as_slice())
            && finite(st.q.as_slice())
            && (k == n
                || (finite(st.s_ux.as_slice())
                    && finite(st.r_uu.as_slice())
                    && finite(st.r.as_slice())
                    && finite(st.a.as_slice())
                    && finite(st.b.as_slice())
                    && finite(st.c.as_slice())))
            && no_nan(st.x_lb.as_slice())
            && no_nan(st.x_ub.as_slice())
            && no_nan(st.u_lb.as_slice())
            && no_nan(st.u_ub.as_slice());
        if !ok {
            return Err(QpError::NonFiniteData);
        }
        if (0..NX).any(|i| st.x_lb[i] > st.x_ub[i])
            || (k < n && (0..NU).any(|i| st.u_lb[i] > st.u_ub[i]))
        {
            return Err(QpError::InconsistentBounds { stage: k });
        }
    }
    Ok(())
}
