//! The reference QP solver: the multiple-shooting QP as one sparse conic problem for
//! `clarabel`. The sparsity pattern is built once (structural zeros kept) and the data are
//! overwritten per solve (`update_P/q/A/b`, which need presolve and chordal decomposition
//! off); a change of the pattern (horizon, fixed x0, which bounds are finite) rebuilds it.
//!
//! Variables `v = [x_0, u_0, x_1, u_1, …, x_N]`; rows: dynamics `x_{k+1} − A x_k − B u_k = c_k`
//! and `x_0 = x0` (zero cone), then `v_i ≤ ub_i`, `−v_i ≤ −lb_i` for the finite bounds
//! (nonnegative cone).

use super::qp::{check_qp, QpError, QpSolution, QpSolver, QpStats, StageQp};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

struct Built {
    key: (usize, Vec<bool>),
    solver: DefaultSolver<f64>,
    p_vals: Vec<f64>,
    a_vals: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

/// Clarabel-backed [`QpSolver`].
pub struct ClarabelQp<const NX: usize, const NU: usize> {
    pub tolerance: f64,
    pub max_iterations: u32,
    built: Option<Built>,
}

impl<const NX: usize, const NU: usize> Default for ClarabelQp<NX, NU> {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 200,
            built: None,
        }
    }
}

/// Column-wise description of the problem matrices.
struct Layout {
    n: usize,
    fixed: bool,
}

impl Layout {
    fn nv(&self, nx: usize, nu: usize) -> usize {
        (self.n + 1) * nx + self.n * nu
    }
}

impl<const NX: usize, const NU: usize> ClarabelQp<NX, NU> {
    pub fn new() -> Self {
        Self::default()
    }

    fn pattern_key(qp: &StageQp<NX, NU>) -> (usize, Vec<bool>) {
        let n = qp.horizon();
        let mut key = vec![qp.x0.is_some()];
        for (k, st) in qp.stages.iter().enumerate() {
            for i in 0..NX {
                key.push(st.x_lb[i].is_finite());
                key.push(st.x_ub[i].is_finite());
            }
            if k < n {
                for i in 0..NU {
                    key.push(st.u_lb[i].is_finite());
                    key.push(st.u_ub[i].is_finite());
                }
            }
        }
        (n, key)
    }

    /// Walks the columns of P (upper triangle) and A in CSC order; `emit_p(col, row, val)`,
    /// `emit_a(col, row, val)`; fills `q` and `b`; returns (rows of A, equality rows).
    fn walk(
        qp: &StageQp<NX, NU>,
        mut emit_p: impl FnMut(usize, usize, f64),
        mut emit_a: impl FnMut(usize, usize, f64),
        q: &mut Vec<f64>,
        b: &mut Vec<f64>,
    ) -> (usize, usize) {
        let lay = Layout {
            n: qp.horizon(),
            fixed: qp.x0.is_some(),
        };
        let n = lay.n;
        let blk = NX + NU;
        let n_eq = n * NX + if lay.fixed { NX } else { 0 };
        q.clear();
        b.clear();
        for k in 0..n {
            b.extend_from_slice(qp.stages[k].c.as_slice());
        }
        if let Some(x0) = &qp.x0 {
            b.extend_from_slice(x0.as_slice());
        }
        let mut ineq_row = n_eq;
        let mut col = 0;
        for k in 0..=n {
            let st = &qp.stages[k];
            let width = if k < n { blk } else { NX };
            for a in 0..width {
                // Hessian column `a` of stage block [[Q, Sᵀ], [S, R]], rows i ≤ a.
                for i in 0..=a {
                    let v = match (i < NX, a < NX) {
                        (true, true) => st.q_xx[(i, a)],
                        (true, false) => st.s_ux[(a - NX, i)],
                        (false, false) => st.r_uu[(i - NX, a - NX)],
                        (false, true) => unreachable!(),
                    };
                    emit_p(col, k * blk + i, v);
                }
                let (lb, ub) = if a < NX {
                    q.push(st.q[a]);
                    // x_k enters dynamics k−1 with +I, dynamics k with −A.
                    if k >= 1 {
                        emit_a(col, (k - 1) * NX + a, 1.0);
                    }
                    if k < n {
                        for r in 0..NX {
                            emit_a(col, k * NX + r, -st.a[(r, a)]);
                        }
                    }
                    if k == 0 && lay.fixed {
                        emit_a(col, n * NX + a, 1.0);
                    }
                    if k == 0 && lay.fixed {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        (st.x_lb[a], st.x_ub[a])
                    }
                } else {
                    let j = a - NX;
                    q.push(st.r[j]);
                    for r in 0..NX {
                        emit_a(col, k * NX + r, -st.b[(r, j)]);
                    }
                    (st.u_lb[j], st.u_ub[j])
                };
                if ub.is_finite() {
                    emit_a(col, ineq_row, 1.0);
                    b.push(ub);
                    ineq_row += 1;
                }
                if lb.is_finite() {
                    emit_a(col, ineq_row, -1.0);
                    b.push(-lb);
                    ineq_row += 1;
                }
                col += 1;
            }
        }
        debug_assert_eq!(col, lay.nv(NX, NU));
        (ineq_row, n_eq)
    }

    fn build(&self, qp: &StageQp<NX, NU>, key: (usize, Vec<bool>)) -> Result<Built, QpError> {
        let nv = Layout {
            n: qp.horizon(),
            fixed: qp.x0.is_some(),
        }
        .nv(NX, NU);
        let mut p_col = vec![0usize; nv + 1];
        let mut p_rows = Vec::new();
        let mut p_vals = Vec::new();
        let mut a_cols = Vec::new();
        let mut a_rows = Vec::new();
        let mut a_vals = Vec::new();
        let mut q = Vec::new();
        let mut b = Vec::new();
        let (m, n_eq) = Self::walk(
            qp,
            |c, r, v| {
                p_col[c + 1] += 1;
                p_rows.push(r);
                p_vals.push(v);
            },
            |c, r, v| {
                a_cols.push(c);
                a_rows.push(r);
                a_vals.push(v);
            },
            &mut q,
            &mut b,
        );
        for c in 0..nv {
            p_col[c + 1] += p_col[c];
        }
        let mut a_colptr = vec![0usize; nv + 1];
        for c in &a_cols {
            a_colptr[c + 1] += 1;
        }
        for c in 0..nv {
            a_colptr[c + 1] += a_colptr[c];
        }
        let p = CscMatrix::new(nv, nv, p_col, p_rows, p_vals.clone());
        let a = CscMatrix::new(m, nv, a_colptr, a_rows, a_vals.clone());
        let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
        if m > n_eq {
            cones.push(SupportedConeT::NonnegativeConeT(m - n_eq));
        }
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.max_iterations,
            tol_gap_abs: self.tolerance,
            tol_gap_rel: self.tolerance,
            tol_feas: self.tolerance,
            tol_ktratio: 1e-8,
            ..DefaultSettings::default()
        };
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| QpError::Numerical(format!("clarabel setup: {e}")))?;
        Ok(Built {
            key,
            solver,
            p_vals,
            a_vals,
            q,
            b,
        })
    }
}

impl<const NX: usize, const NU: usize> QpSolver<NX, NU> for ClarabelQp<NX, NU> {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(
        &mut self,
        qp: &StageQp<NX, NU>,
        sol: &mut QpSolution<NX, NU>,
    ) -> Result<QpStats, QpError> {
        check_qp(qp, sol)?;
        let key = Self::pattern_key(qp);
        let rebuild = self.built.as_ref().is_none_or(|b| b.key != key);
        if rebuild {
            self.built = Some(self.build(qp, key)?);
        } else if let Some(bt) = self.built.as_mut() {
            bt.p_vals.clear();
            bt.a_vals.clear();
            let (pv, av) = (&mut bt.p_vals, &mut bt.a_vals);
            Self::walk(
                qp,
                |_, _, v| pv.push(v),
                |_, _, v| av.push(v),
                &mut bt.q,
                &mut bt.b,
            );
            let upd = bt
                .solver
                .update_P(&bt.p_vals)
                .and_then(|_| bt.solver.update_A(&bt.a_vals))
                .and_then(|_| bt.solver.update_q(&bt.q))
                .and_then(|_| bt.solver.update_b(&bt.b));
            if let Err(e) = upd {
                return Err(QpError::Numerical(format!("clarabel data update: {e}")));
            }
        }
        let Some(bt) = self.built.as_mut() else {
            return Err(QpError::Numerical("clarabel solver missing".into()));
        };
        bt.solver.solve();
        let s = &bt.solver.solution;
        match s.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(QpError::Infeasible("primal infeasible".into()))
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                return Err(QpError::Infeasible("dual infeasible (unbounded)".into()))
            }
            SolverStatus::MaxIterations => {
                return Err(QpError::MaxIterations {
                    iterations: s.iterations as usize,
                })
            }
            other => return Err(QpError::Numerical(format!("clarabel status {other:?}"))),
        }
        if s.x.iter().any(|v| !v.is_finite()) {
            return Err(QpError::Numerical(
                "clarabel returned non-finite values".into(),
            ));
        }
        let n = qp.horizon();
        let blk = NX + NU;
        for k in 0..=n {
            for i in 0..NX {
                sol.x[k][i] = s.x[k * blk + i];
            }
            if k < n {
                for j in 0..NU {
                    sol.u[k][j] = s.x[k * blk + NX + j];
                }
            }
        }
        Ok(QpStats {
            iterations: s.iterations as usize,
        })
    }
}
