//! Nonlinear moving-horizon estimation by real-time iteration (seed 004, SPEC §5).
//!
//! Window of N intervals (N + 1 angle measurements y_0..y_N, N applied torques ū_k):
//! ```text
//! min  ½‖x_0 − x̄_0‖²_W  +  Σ_{k=0}^{N} ½‖[φ1, φ2]_k − y_k‖²_{Q_E}  +  Σ_{k<N} ½ R_E (u_k − ū_k)²
//! s.t. x_{k+1} = F(x_k, u_k) (RK4, ZOH),  |φ̇| ≤ velocity_bound,  |u_k| ≤ torque_bound
//! ```
//! The estimate is x_N. The input is a decision variable (deviations absorb actuator error
//! and unmodelled dynamics, as in seed 004). Arrival cost ([`ArrivalCost`]): none (seed 004),
//! fixed weights, or EKF-style — W = Π⁻¹ with Π updated by the dropped measurement and
//! propagated through the linearized first interval at every shift, in the cost's own units
//! (measurement covariance Q_E⁻¹, process covariance B R_E⁻¹ Bᵀ + εI). The prior mean is the
//! previous window's estimate of the new first node.
//!
//! RTI split: [`Nmhe::prepare`] (after the torque is sent, before the next measurement):
//! shift, predict the new node, linearize; [`Nmhe::estimate`] (measurement in): the newest
//! residual enters the last stage's gradient, one QP, full step.

use super::clarabel_qp::ClarabelQp;
use super::config::{ArrivalCost, NmheConfig, QpSolverKind};
use super::qp::{QpError, QpSolution, QpSolver, StageQp};
use super::riccati::{IpmSettings, RiccatiIpm};
use crate::error::ConfigError;
use crate::model::derivatives::rk4_step_sens;
use crate::model::{Params, State};
use nalgebra::{Matrix2, Matrix4, SMatrix, Vector4};

/// Counters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NmheStats {
    pub solves: u64,
    pub failures: u64,
    pub qp_iterations_total: u64,
    pub qp_iterations_max: usize,
    pub last_qp_iterations: usize,
}

/// The estimator.
pub struct Nmhe {
    params: Params,
    cfg: NmheConfig,
    x: Vec<State>,
    u: Vec<f64>,
    y: Vec<[f64; 2]>,
    u_meas: Vec<f64>,
    x_prior: State,
    /// Arrival covariance Π (EKF-style) in cost units.
    cov: Matrix4<f64>,
    qp: StageQp<4, 1>,
    sol: QpSolution<4, 1>,
    solver: Box<dyn QpSolver<4, 1>>,
    prepared: bool,
    stats: NmheStats,
    last_error: Option<QpError>,
}

fn to_vec(x: &State) -> Vector4<f64> {
    Vector4::new(x[0], x[1], x[2], x[3])
}

impl Nmhe {
    /// A window filled with `x_init` at rest (its angles as the past measurements, zero
    /// torque) — seed 004 filled the buffer for 50 samples before starting.
    pub fn new(params: Params, cfg: NmheConfig, x_init: &State) -> Result<Self, ConfigError> {
        cfg.validate("nmhe")?;
        params.check()?;
        let n = cfg.horizon;
        let solver: Box<dyn QpSolver<4, 1>> = match cfg.qp_solver {
            QpSolverKind::Riccati => Box::new(RiccatiIpm::<4, 1>::new(n, IpmSettings::default())),
            QpSolverKind::Clarabel => Box::new(ClarabelQp::<4, 1>::new()),
        };
        let mut me = Self {
            params,
            cfg,
            x: vec![*x_init; n + 1],
            u: vec![0.0; n],
            y: vec![[x_init[0], x_init[2]]; n + 1],
            u_meas: vec![0.0; n],
            x_prior: *x_init,
            cov: Matrix4::zeros(),
            qp: StageQp::new(n),
            sol: QpSolution::new(n),
            solver,
            prepared: false,
            stats: NmheStats::default(),
            last_error: None,
        };
        me.reset_covariance();
        Ok(me)
    }

    /// Replaces the QP solver.
    pub fn with_solver(mut self, solver: Box<dyn QpSolver<4, 1>>) -> Self {
        self.solver = solver;
        self
    }

    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    fn reset_covariance(&mut self) {
        let [q1, q2] = self.cfg.q_meas;
        self.cov = Matrix4::from_diagonal(&Vector4::new(1.0 / q1, 100.0, 1.0 / q2, 100.0));
    }

    /// Restarts from a known state: the window is the unforced trajectory that ends at
    /// `x_init` (integrated backwards over the window; at rest it is the constant state), its
    /// angles taken as the past measurements.
    pub fn reset(&mut self, x_init: &State) {
        let n = self.cfg.horizon;
        self.x[n] = *x_init;
        for k in (0..n).rev() {
            let back = crate::model::integrate::rk4_step(
                &self.params,
                &self.x[k + 1],
                0.0,
                [0.0; 2],
                -self.cfg.ts,
            );
            self.x[k] = if back.iter().all(|v| v.is_finite()) {
                back
            } else {
                self.x[k + 1]
            };
        }
        for k in 0..=n {
            self.y[k] = [self.x[k][0], self.x[k][2]];
        }
        self.u.iter_mut().for_each(|v| *v = 0.0);
        self.u_meas.iter_mut().for_each(|v| *v = 0.0);
        self.x_prior = self.x[0];
        self.reset_covariance();
        self.prepared = false;
    }

    /// The angle reference changed by `delta` (encoder re-zero): shift the window, its
    /// measurements and the prior so the estimate's velocities are not disturbed.
    pub fn shift_angles(&mut self, delta: [f64; 2]) {
        for x in self.x.iter_mut().chain(std::iter::once(&mut self.x_prior)) {
            x[0] += delta[0];
            x[2] += delta[1];
        }
        for y in self.y.iter_mut() {
            y[0] += delta[0];
            y[1] += delta[1];
        }
        self.prepared = false;
    }

    pub fn stats(&self) -> NmheStats {
        self.stats
    }

    pub fn last_error(&self) -> Option<&QpError> {
        self.last_error.as_ref()
    }

    /// The current estimate x_N.
    pub fn estimate_now(&self) -> State {
        self.x[self.cfg.horizon]
    }

    /// The QP of the last estimation phase (for diagnostics and solver comparisons).
    pub fn last_qp(&self) -> &StageQp<4, 1> {
        &self.qp
    }

    /// The estimated window x_0..x_N.
    pub fn window(&self) -> &[State] {
        &self.x
    }

    /// EKF-style update of the arrival covariance across the dropped first interval.
    fn update_arrival(&mut self) {
        if !matches!(self.cfg.arrival, ArrivalCost::Ekf) {
            return;
        }
        let s = rk4_step_sens(&self.params, &self.x[0], self.u[0], self.cfg.ts);
        let a = Matrix4::from_fn(|i, j| s.a[i][j]);
        let b = Vector4::new(s.b[0], s.b[1], s.b[2], s.b[3]);
        let c = SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let rm = Matrix2::new(1.0 / self.cfg.q_meas[0], 0.0, 0.0, 1.0 / self.cfg.q_meas[1]);
        let pc = self.cov * c.transpose();
        let sm = c * pc + rm;
        let Some(si) = sm.try_inverse() else {
            self.reset_covariance();
            return;
        };
        let post = self.cov - pc * si * pc.transpose();
        let qproc = b * b.transpose() / self.cfg.r_input + Matrix4::identity() * 1e-6;
        let mut next = a * post * a.transpose() + qproc;
        next = 0.5 * (next + next.transpose());
        if next.iter().all(|v| v.is_finite()) {
            self.cov = next;
        } else {
            self.reset_covariance();
        }
    }

    fn arrival_weight(&self) -> Option<Matrix4<f64>> {
        match self.cfg.arrival {
            ArrivalCost::None => None,
            ArrivalCost::Fixed { weights } => Some(Matrix4::from_diagonal(&Vector4::from(weights))),
            ArrivalCost::Ekf => self.cov.cholesky().map(|c| {
                let w = c.inverse();
                0.5 * (w + w.transpose())
            }),
        }
    }

    fn linearize(&mut self) {
        let n = self.cfg.horizon;
        let [q1, q2] = self.cfg.q_meas;
        let re = self.cfg.r_input;
        let vb = self.cfg.velocity_bound;
        let tb = self.cfg.torque_bound;
        let w0 = self.arrival_weight();
        for k in 0..=n {
            let xk = self.x[k];
            let st = &mut self.qp.stages[k];
            let mut h = Matrix4::from_diagonal(&Vector4::new(q1, 0.0, q2, 0.0));
            let mut g = Vector4::new(
                q1 * (xk[0] - self.y[k][0]),
                0.0,
                q2 * (xk[2] - self.y[k][1]),
                0.0,
            );
            if k == 0 {
                if let Some(w) = &w0 {
                    h += w;
                    g += w * (to_vec(&xk) - to_vec(&self.x_prior));
                }
            }
            st.q_xx = h;
            st.q = g;
            st.x_lb = Vector4::new(
                f64::NEG_INFINITY,
                -vb - xk[1],
                f64::NEG_INFINITY,
                -vb - xk[3],
            );
            st.x_ub = Vector4::new(f64::INFINITY, vb - xk[1], f64::INFINITY, vb - xk[3]);
            if k < n {
                let s = rk4_step_sens(&self.params, &xk, self.u[k], self.cfg.ts);
                st.a = Matrix4::from_fn(|i, j| s.a[i][j]);
                st.b = SMatrix::<f64, 4, 1>::new(s.b[0], s.b[1], s.b[2], s.b[3]);
                for i in 0..4 {
                    st.c[i] = s.x[i] - self.x[k + 1][i];
                }
                st.r_uu[(0, 0)] = re;
                st.r[0] = re * (self.u[k] - self.u_meas[k]);
                st.u_lb[0] = -tb - self.u[k];
                st.u_ub[0] = tb - self.u[k];
            }
        }
        self.qp.x0 = None;
    }

    /// Preparation: `u_applied` is the torque applied over the interval that ends at the
    /// next measurement.
    pub fn prepare(&mut self, u_applied: f64) {
        let n = self.cfg.horizon;
        let u_applied = if u_applied.is_finite() {
            u_applied
        } else {
            0.0
        };
        self.update_arrival();
        self.x_prior = self.x[1];
        self.x.rotate_left(1);
        self.u.rotate_left(1);
        self.y.rotate_left(1);
        self.u_meas.rotate_left(1);
        self.u[n - 1] = u_applied;
        self.u_meas[n - 1] = u_applied;
        let s = rk4_step_sens(&self.params, &self.x[n - 1], u_applied, self.cfg.ts);
        self.x[n] = s.x;
        self.y[n] = [s.x[0], s.x[2]];
        self.linearize();
        self.prepared = true;
    }

    /// Estimation phase: angle measurement `y = [φ1, φ2]` of now. Returns x̂ (on a failed QP
    /// the model prediction, counted in the stats).
    pub fn estimate(&mut self, y: [f64; 2]) -> State {
        let n = self.cfg.horizon;
        if !(y[0].is_finite() && y[1].is_finite()) {
            self.stats.failures += 1;
            self.last_error = Some(QpError::NonFiniteData);
            return self.x[n];
        }
        self.y[n] = y;
        if !self.prepared {
            self.linearize();
        } else {
            let [q1, q2] = self.cfg.q_meas;
            let xn = self.x[n];
            self.qp.stages[n].q = Vector4::new(q1 * (xn[0] - y[0]), 0.0, q2 * (xn[2] - y[1]), 0.0);
        }
        self.prepared = false;
        self.stats.solves += 1;
        match self.solver.solve(&self.qp, &mut self.sol) {
            Ok(st) => {
                for k in 0..=n {
                    for i in 0..4 {
                        self.x[k][i] += self.sol.x[k][i];
                    }
                    if k < n {
                        self.u[k] += self.sol.u[k][0];
                    }
                }
                self.stats.qp_iterations_total += st.iterations as u64;
                self.stats.qp_iterations_max = self.stats.qp_iterations_max.max(st.iterations);
                self.stats.last_qp_iterations = st.iterations;
                self.last_error = None;
            }
            Err(e) => {
                self.stats.failures += 1;
                self.stats.last_qp_iterations = 0;
                self.last_error = Some(e);
            }
        }
        self.x[n]
    }

    /// One sample: `prepare(u_prev)` then `estimate(y)`.
    pub fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        self.prepare(u_prev);
        self.estimate(y)
    }
}
