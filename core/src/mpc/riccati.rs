//! Structure-exploiting primal–dual interior-point QP solver (HPIPM-style) for [`StageQp`].
//!
//! Mehrotra predictor–corrector on the box constraints with slacks (infeasible start); each
//! Newton step is an equality-constrained LQ problem whose Hessian carries the diagonal barrier
//! terms Σ = λ/s, solved by one backward Riccati recursion (factorization shared by predictor
//! and corrector, only the vector pass is repeated) and a forward rollout. Cost per iteration
//! O(N (nx³ + nu³)). All workspace is allocated in [`RiccatiIpm::new`]; a QP of another
//! horizon reallocates once.

use super::qp::{check_qp, QpError, QpSolution, QpSolver, QpStats, StageQp};
use nalgebra::{Cholesky, SMatrix, SVector};

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpmSettings {
    pub max_iterations: usize,
    /// Stationarity / feasibility tolerance (∞-norm, relative to the largest gradient,
    /// defect or initial-value entry of the QP, floored at 1e-6).
    pub tol_residual: f64,
    /// Complementarity tolerance (mean s·λ; scaled down with data smaller than 1).
    pub tol_mu: f64,
    /// Fraction-to-boundary factor.
    pub tau: f64,
}

impl Default for IpmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 60,
            tol_residual: 1e-9,
            tol_mu: 1e-10,
            tau: 0.995,
        }
    }
}

/// Slacks and multipliers of the box constraints of one vector.
#[derive(Debug, Clone, Copy)]
struct BoxSet<const M: usize> {
    lb: SVector<f64, M>,
    ub: SVector<f64, M>,
    has_l: [bool; M],
    has_u: [bool; M],
    sl: SVector<f64, M>,
    su: SVector<f64, M>,
    ll: SVector<f64, M>,
    lu: SVector<f64, M>,
    rl: SVector<f64, M>,
    ru: SVector<f64, M>,
    rcl: SVector<f64, M>,
    rcu: SVector<f64, M>,
    dsl: SVector<f64, M>,
    dsu: SVector<f64, M>,
    dll: SVector<f64, M>,
    dlu: SVector<f64, M>,
}

impl<const M: usize> BoxSet<M> {
    fn new() -> Self {
        let z = SVector::zeros();
        Self {
            lb: z,
            ub: z,
            has_l: [false; M],
            has_u: [false; M],
            sl: z,
            su: z,
            ll: z,
            lu: z,
            rl: z,
            ru: z,
            rcl: z,
            rcu: z,
            dsl: z,
            dsu: z,
            dll: z,
            dlu: z,
        }
    }

    fn setup(
        &mut self,
        lb: &SVector<f64, M>,
        ub: &SVector<f64, M>,
        active: bool,
        z: &SVector<f64, M>,
    ) {
        self.lb = *lb;
        self.ub = *ub;
        for i in 0..M {
            self.has_l[i] = active && lb[i].is_finite();
            self.has_u[i] = active && ub[i].is_finite();
            self.sl[i] = if self.has_l[i] {
                (z[i] - lb[i]).max(1.0)
            } else {
                1.0
            };
            self.su[i] = if self.has_u[i] {
                (ub[i] - z[i]).max(1.0)
            } else {
                1.0
            };
            self.ll[i] = if self.has_l[i] { 1.0 } else { 0.0 };
            self.lu[i] = if self.has_u[i] { 1.0 } else { 0.0 };
        }
    }

    fn count(&self) -> usize {
        self.has_l.iter().filter(|b| **b).count() + self.has_u.iter().filter(|b| **b).count()
    }

    /// Primal bound residuals; returns (max |r|, Σ s·λ).
    fn residuals(&mut self, z: &SVector<f64, M>) -> (f64, f64) {
        let mut worst: f64 = 0.0;
        let mut comp = 0.0;
        for i in 0..M {
            if self.has_l[i] {
                self.rl[i] = z[i] - self.lb[i] - self.sl[i];
                worst = worst.max(self.rl[i].abs());
                comp += self.sl[i] * self.ll[i];
            }
            if self.has_u[i] {
                self.ru[i] = z[i] + self.su[i] - self.ub[i];
                worst = worst.max(self.ru[i].abs());
                comp += self.su[i] * self.lu[i];
            }
        }
        (worst, comp)
    }

    /// Multiplier part of the stationarity residual: −λl + λu.
    fn dual_term(&self) -> SVector<f64, M> {
        self.lu - self.ll
    }

    /// Complementarity right-hand sides; `corrector` adds the Mehrotra second-order term
    /// from the stored affine step.
    fn set_rc(&mut self, sigma_mu: f64, corrector: bool) {
        for i in 0..M {
            if self.has_l[i] {
                self.rcl[i] = self.sl[i] * self.ll[i] - sigma_mu
                    + if corrector {
                        self.dsl[i] * self.dll[i]
                    } else {
                        0.0
                    };
            }
            if self.has_u[i] {
                self.rcu[i] = self.su[i] * self.lu[i] - sigma_mu
                    + if corrector {
                        self.dsu[i] * self.dlu[i]
                    } else {
                        0.0
                    };
            }
        }
    }

    fn sigma(&self) -> SVector<f64, M> {
        let mut s = SVector::zeros();
        for i in 0..M {
            if self.has_l[i] {
                s[i] += self.ll[i] / self.sl[i];
            }
            if self.has_u[i] {
                s[i] += self.lu[i] / self.su[i];
            }
        }
        s
    }

    fn grad_term(&self) -> SVector<f64, M> {
        let mut g = SVector::zeros();
        for i in 0..M {
            if self.has_l[i] {
                g[i] += (self.rcl[i] + self.ll[i] * self.rl[i]) / self.sl[i];
            }
            if self.has_u[i] {
                g[i] += (-self.rcu[i] + self.lu[i] * self.ru[i]) / self.su[i];
            }
        }
        g
    }

    fn recover(&mut self, dz: &SVector<f64, M>) {
        for i in 0..M {
            if self.has_l[i] {
                self.dsl[i] = dz[i] + self.rl[i];
                self.dll[i] = (-self.rcl[i] - self.ll[i] * self.dsl[i]) / self.sl[i];
            }
            if self.has_u[i] {
                self.dsu[i] = -self.ru[i] - dz[i];
                self.dlu[i] = (-self.rcu[i] - self.lu[i] * self.dsu[i]) / self.su[i];
            }
        }
    }

    fn max_step(&self, mut alpha: f64) -> f64 {
        let lim = |a: &mut f64, v: f64, d: f64| {
            if d < 0.0 {
                *a = a.min(-v / d);
            }
        };
        for i in 0..M {
            if self.has_l[i] {
                lim(&mut alpha, self.sl[i], self.dsl[i]);
                lim(&mut alpha, self.ll[i], self.dll[i]);
            }
            if self.has_u[i] {
                lim(&mut alpha, self.su[i], self.dsu[i]);
                lim(&mut alpha, self.lu[i], self.dlu[i]);
            }
        }
        alpha
    }

    /// Σ (s + α ds)(λ + α dλ).
    fn comp_after(&self, alpha: f64) -> f64 {
        let mut c = 0.0;
        for i in 0..M {
            if self.has_l[i] {
                c += (self.sl[i] + alpha * self.dsl[i]) * (self.ll[i] + alpha * self.dll[i]);
            }
            if self.has_u[i] {
                c += (self.su[i] + alpha * self.dsu[i]) * (self.lu[i] + alpha * self.dlu[i]);
            }
        }
        c
    }

    fn step(&mut self, alpha: f64) {
        for i in 0..M {
            if self.has_l[i] {
                self.sl[i] += alpha * self.dsl[i];
                self.ll[i] += alpha * self.dll[i];
            }
            if self.has_u[i] {
                self.su[i] += alpha * self.dsu[i];
                self.lu[i] += alpha * self.dlu[i];
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct StageWs<const NX: usize, const NU: usize> {
    x: SVector<f64, NX>,
    u: SVector<f64, NU>,
    /// Multiplier of the dynamics constraint that ends at this stage (unused at stage 0).
    pi: SVector<f64, NX>,
    bx: BoxSet<NX>,
    bu: BoxSet<NU>,
    rq_x: SVector<f64, NX>,
    rq_u: SVector<f64, NU>,
    re: SVector<f64, NX>,
    gx: SVector<f64, NX>,
    gu: SVector<f64, NU>,
    p_mat: SMatrix<f64, NX, NX>,
    k_mat: SMatrix<f64, NU, NX>,
    rbar_inv: SMatrix<f64, NU, NU>,
    p_vec: SVector<f64, NX>,
    kff: SVector<f64, NU>,
    dx: SVector<f64, NX>,
    du: SVector<f64, NU>,
    dpi: SVector<f64, NX>,
}

impl<const NX: usize, const NU: usize> StageWs<NX, NU> {
    fn new() -> Self {
        Self {
            x: SVector::zeros(),
            u: SVector::zeros(),
            pi: SVector::zeros(),
            bx: BoxSet::new(),
            bu: BoxSet::new(),
            rq_x: SVector::zeros(),
            rq_u: SVector::zeros(),
            re: SVector::zeros(),
            gx: SVector::zeros(),
            gu: SVector::zeros(),
            p_mat: SMatrix::zeros(),
            k_mat: SMatrix::zeros(),
            rbar_inv: SMatrix::zeros(),
            p_vec: SVector::zeros(),
            kff: SVector::zeros(),
            dx: SVector::zeros(),
            du: SVector::zeros(),
            dpi: SVector::zeros(),
        }
    }
}

/// The Riccati-recursion interior-point solver.
pub struct RiccatiIpm<const NX: usize, const NU: usize> {
    pub settings: IpmSettings,
    ws: Vec<StageWs<NX, NU>>,
}

impl<const NX: usize, const NU: usize> RiccatiIpm<NX, NU> {
    pub fn new(horizon: usize, settings: IpmSettings) -> Self {
        Self {
            settings,
            ws: vec![StageWs::new(); horizon + 1],
        }
    }

    /// Stationarity and dynamics residuals; returns (max residual, Σ s·λ, number of bounds).
    fn residuals(&mut self, qp: &StageQp<NX, NU>) -> (f64, f64, usize) {
        let n = qp.horizon();
        let fixed = qp.x0.is_some();
        let mut worst: f64 = 0.0;
        let mut comp = 0.0;
        let mut m = 0;
        for k in 0..=n {
            let st = &qp.stages[k];
            let (pi_next, x_next) = if k < n {
                (self.ws[k + 1].pi, self.ws[k + 1].x)
            } else {
                (SVector::zeros(), SVector::zeros())
            };
            let w = &mut self.ws[k];
            let mut rq_x = st.q_xx * w.x + st.q + w.bx.dual_term();
            if k < n {
                rq_x += st.s_ux.transpose() * w.u + st.a.transpose() * pi_next;
                let rq_u = st.r_uu * w.u
                    + st.s_ux * w.x
                    + st.r
                    + st.b.transpose() * pi_next
                    + w.bu.dual_term();
                w.re = st.a * w.x + st.b * w.u + st.c - x_next;
                worst = worst.max(rq_u.amax()).max(w.re.amax());
                w.rq_u = rq_u;
            }
            if k > 0 {
                rq_x -= w.pi;
            }
            w.rq_x = rq_x;
            if !(k == 0 && fixed) {
                worst = worst.max(rq_x.amax());
            }
            let (rb, cb) = w.bx.residuals(&w.x.clone());
            let (ru, cu) = if k < n {
                w.bu.residuals(&w.u.clone())
            } else {
                (0.0, 0.0)
            };
            worst = worst.max(rb).max(ru);
            comp += cb + cu;
            m += w.bx.count() + if k < n { w.bu.count() } else { 0 };
        }
        (worst, comp, m)
    }

    /// Backward Riccati factorization with the barrier diagonal.
    fn factorize(&mut self, qp: &StageQp<NX, NU>) -> Result<(), QpError> {
        let n = qp.horizon();
        let st = &qp.stages[n];
        let sig = self.ws[n].bx.sigma();
        let mut p = st.q_xx + SMatrix::from_diagonal(&sig);
        self.ws[n].p_mat = p;
        for k in (0..n).rev() {
            let st = &qp.stages[k];
            let w = &mut self.ws[k];
            let pb = p * st.b;
            let rbar = st.r_uu + SMatrix::from_diagonal(&w.bu.sigma()) + st.b.transpose() * pb;
            let rbar = 0.5 * (rbar + rbar.transpose());
            let sbar = st.s_ux + pb.transpose() * st.a;
            let chol = Cholesky::new(rbar).ok_or_else(|| {
                QpError::Numerical(format!(
                    "reduced Hessian not positive definite at stage {k}"
                ))
            })?;
            let rinv = chol.inverse();
            let kmat = -(rinv * sbar);
            // Joseph form P = Q̃ + KᵀR̃K + KᵀS + SᵀK + (A+BK)ᵀP(A+BK): a sum of PSD terms
            // (for S = 0), robust where the barrier makes Σ huge (the short form
            // Q̃ + AᵀPA − SbarᵀRbar⁻¹Sbar cancels catastrophically there).
            let qx = st.q_xx + SMatrix::from_diagonal(&w.bx.sigma());
            let ru = st.r_uu + SMatrix::from_diagonal(&w.bu.sigma());
            let acl = st.a + st.b * kmat;
            let ks = kmat.transpose() * st.s_ux;
            let mut pn =
                qx + kmat.transpose() * ru * kmat + ks + ks.transpose() + acl.transpose() * p * acl;
            pn = 0.5 * (pn + pn.transpose());
            w.rbar_inv = rinv;
            w.k_mat = kmat;
            w.p_mat = pn;
            p = pn;
        }
        Ok(())
    }

    /// Vector pass, forward rollout and recovery of slack/multiplier steps.
    fn direction(&mut self, qp: &StageQp<NX, NU>) -> Result<(), QpError> {
        let n = qp.horizon();
        let fixed = qp.x0.is_some();
        for k in 0..=n {
            let w = &mut self.ws[k];
            w.gx = w.rq_x + w.bx.grad_term();
            if k < n {
                w.gu = w.rq_u + w.bu.grad_term();
            }
        }
        self.ws[n].p_vec = self.ws[n].gx;
        for k in (0..n).rev() {
            let st = &qp.stages[k];
            let (p_next, pm_next) = (self.ws[k + 1].p_vec, self.ws[k + 1].p_mat);
            let w = &mut self.ws[k];
            let pp = p_next + pm_next * w.re;
            let rbar = w.gu + st.b.transpose() * pp;
            w.kff = -(w.rbar_inv * rbar);
            w.p_vec = w.gx + st.a.transpose() * pp + w.k_mat.transpose() * rbar;
        }
        let dx0 = if fixed {
            SVector::zeros()
        } else {
            let chol = Cholesky::new(self.ws[0].p_mat).ok_or_else(|| {
                QpError::Numerical("initial-stage Hessian not positive definite".into())
            })?;
            -chol.solve(&self.ws[0].p_vec)
        };
        self.ws[0].dx = dx0;
        for k in 0..n {
            let st = &qp.stages[k];
            let w = &mut self.ws[k];
            w.du = w.k_mat * w.dx + w.kff;
            let dxn = st.a * w.dx + st.b * w.du + w.re;
            let (dx, du) = (w.dx, w.du);
            w.bx.recover(&dx);
            w.bu.recover(&du);
            let nx = &mut self.ws[k + 1];
            nx.dx = dxn;
            nx.dpi = nx.p_mat * dxn + nx.p_vec;
        }
        let dx = self.ws[n].dx;
        self.ws[n].bx.recover(&dx);
        Ok(())
    }

    fn max_step(&self, n: usize) -> f64 {
        let mut a: f64 = 1.0;
        for (k, w) in self.ws.iter().enumerate().take(n + 1) {
            a = w.bx.max_step(a);
            if k < n {
                a = w.bu.max_step(a);
            }
        }
        a
    }

    fn comp_after(&self, n: usize, alpha: f64) -> f64 {
        let mut c = 0.0;
        for (k, w) in self.ws.iter().enumerate().take(n + 1) {
            c += w.bx.comp_after(alpha);
            if k < n {
                c += w.bu.comp_after(alpha);
            }
        }
        c
    }

    fn set_rc(&mut self, n: usize, sigma_mu: f64, corrector: bool) {
        for (k, w) in self.ws.iter_mut().enumerate().take(n + 1) {
            w.bx.set_rc(sigma_mu, corrector);
            if k < n {
                w.bu.set_rc(sigma_mu, corrector);
            }
        }
    }
}

impl<const NX: usize, const NU: usize> QpSolver<NX, NU> for RiccatiIpm<NX, NU> {
    fn name(&self) -> &'static str {
        "riccati"
    }

    fn solve(
        &mut self,
        qp: &StageQp<NX, NU>,
        sol: &mut QpSolution<NX, NU>,
    ) -> Result<QpStats, QpError> {
        check_qp(qp, sol)?;
        let n = qp.horizon();
        if self.ws.len() != n + 1 {
            self.ws = vec![StageWs::new(); n + 1];
        }
        let fixed = qp.x0.is_some();
        for k in 0..=n {
            let st = &qp.stages[k];
            let w = &mut self.ws[k];
            w.x = SVector::zeros();
            w.u = SVector::zeros();
            w.pi = SVector::zeros();
            if k == 0 {
                if let Some(x0) = &qp.x0 {
                    w.x = *x0;
                }
            }
            let x = w.x;
            let u = w.u;
            w.bx.setup(&st.x_lb, &st.x_ub, !(k == 0 && fixed), &x);
            w.bu.setup(&st.u_lb, &st.u_ub, k < n, &u);
        }
        let s = self.settings;
        // Residual tolerance relative to the size of the data (gradients, defects, x0).
        let mut scale: f64 = 0.0;
        for (k, st) in qp.stages.iter().enumerate() {
            scale = scale.max(st.q.amax());
            if k < n {
                scale = scale.max(st.r.amax()).max(st.c.amax());
            }
        }
        if let Some(x0) = &qp.x0 {
            scale = scale.max(x0.amax());
        }
        // Relative to the data both ways: a QP whose gradients are 1e-5 (an MHE window that
        // already fits) needs correspondingly tighter absolute tolerances.
        let scale = scale.max(1e-6);
        let tol_res = s.tol_residual * scale;
        let tol_mu = s.tol_mu * scale.min(1.0);
        for it in 0..s.max_iterations {
            let (res, comp, m) = self.residuals(qp);
            let mu = if m > 0 { comp / m as f64 } else { 0.0 };
            if !(res.is_finite() && mu.is_finite()) {
                return Err(QpError::Numerical(format!(
                    "non-finite iterate at iteration {it}"
                )));
            }
            if res <= tol_res && mu <= tol_mu {
                for k in 0..=n {
                    sol.x[k] = self.ws[k].x;
                    if k < n {
                        sol.u[k] = self.ws[k].u;
                    }
                }
                return Ok(QpStats { iterations: it });
            }
            self.factorize(qp)?;
            // Predictor (affine scaling).
            self.set_rc(n, 0.0, false);
            self.direction(qp)?;
            let alpha_aff = self.max_step(n);
            let sigma_mu = if m > 0 {
                let mu_aff = self.comp_after(n, alpha_aff) / m as f64;
                let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
                // Never aim below a tenth of the tolerance: a vanishing barrier only
                // degrades the conditioning once the residuals sit at rounding level.
                (sigma * mu).max(0.1 * tol_mu)
            } else {
                0.0
            };
            // Corrector.
            self.set_rc(n, sigma_mu, true);
            self.direction(qp)?;
            let mut alpha = (s.tau * self.max_step(n)).min(1.0);
            if m > 0 && self.comp_after(n, alpha) / m as f64 >= mu {
                // Safeguard: the second-order correction did not reduce complementarity
                // (it can cycle when both bounds of a variable carry large multipliers):
                // take the plain centred Newton step instead.
                self.set_rc(n, sigma_mu, false);
                self.direction(qp)?;
                alpha = (s.tau * self.max_step(n)).min(1.0);
            }
            let alpha = if m == 0 { 1.0 } else { alpha };
            for k in 0..=n {
                let w = &mut self.ws[k];
                w.x += alpha * w.dx;
                w.pi += alpha * w.dpi;
                w.bx.step(alpha);
                if k < n {
                    w.u += alpha * w.du;
                    w.bu.step(alpha);
                }
            }
        }
        Err(QpError::MaxIterations {
            iterations: s.max_iterations,
        })
    }
}
