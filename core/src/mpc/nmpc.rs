//! NMPC by real-time iteration (seed 004, SPEC §6).
//!
//! **OCP.** Direct multiple shooting over N intervals of Ts, one RK4 step per interval with
//! exact sensitivities. State `z = [φ1, φ̇1, φ2, φ̇2, u]` (u = the torque applied over the
//! previous interval), input `w = u̇`: interval k applies `u_k⁺ = z_k[4] + Ts·w_k` held
//! constant (zero-order hold, as the driver holds it) and `z_{k+1} = [F(x_k, u_k⁺), u_k⁺]`.
//! Gauss–Newton cost `Σ ½‖ρ(z_k)‖²_Q + ½ R w_k²` plus `½‖ρ(z_N)‖²_P` with the residual
//! `ρ = [cos φ1 − cos φ1*, sin φ1 − sin φ1*, φ̇1, cos θ2 − cos θ2*, sin θ2 − sin θ2*, φ̇2, u − u*]`
//! (θ2 = φ1 + φ2 by default, see [`Link2Angle`]). Bounds `|u| ≤ limit` and φ1 bounds on
//! stages 1..N, optional `|w| ≤ rate`.
//!
//! **RTI.** [`Nmpc::prepare`] (before the measurement): shift, choose the weight set, linearize
//! and build the QP. [`Nmpc::feedback`]: initial value embedding (`Δz_0 = ẑ − z̄_0`), one QP,
//! full step, first input out. A failed QP keeps the shifted plan (its first input is sent)
//! and is counted — never a panic, never a non-finite torque.

use super::config::{Link2Angle, NmpcConfig, WeightSet};
use super::ocp::{qp_solver, shoot};
use super::qp::{QpError, QpSolution, QpSolver, StageQp};
use crate::error::ConfigError;
use crate::model::{wrap_pi, Params, State};
use nalgebra::{SMatrix, SVector};

pub use super::ocp::AugState;

/// An equilibrium to track: angles (SPEC convention) and the torque that holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub phi1: f64,
    pub phi2: f64,
    pub u_ref: f64,
}

impl Target {
    /// The (forced) equilibrium at `[φ1, 0, φ2, 0]`: link 2 must be vertical
    /// (|sin(φ1 + φ2)| ≤ 1e-6); then `u_ref = −θ4 g sin φ1`.
    pub fn equilibrium(p: &Params, phi1: f64, phi2: f64) -> Result<Self, String> {
        crate::model::linearize::holding_torque(p, phi1, phi2, 1e-6)
            .map(|u_ref| Self { phi1, phi2, u_ref })
            .ok_or_else(|| {
                format!(
                    "[{phi1}, {phi2}] is no equilibrium: link 2 must be vertical (sin(φ1+φ2) = {:.3})",
                    (phi1 + phi2).sin()
                )
            })
    }

    /// ↑↑ (both links up).
    pub fn upright() -> Self {
        Self {
            phi1: 0.0,
            phi2: 0.0,
            u_ref: 0.0,
        }
    }
}

/// Which weight set is in use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightMode {
    Swing,
    Balance,
}

/// Result of one feedback phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Torque to apply over the next interval (finite, within the limit).
    pub u: f64,
    /// QP iterations (0 if the QP failed).
    pub qp_iterations: usize,
    /// `Some` when the QP failed and the shifted plan was used.
    pub error: Option<QpError>,
    pub mode: WeightMode,
}

/// Counters over the controller's life.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NmpcStats {
    pub solves: u64,
    pub failures: u64,
    pub qp_iterations_total: u64,
    pub qp_iterations_max: usize,
    /// Plans started over because the estimate jumped away from the prediction.
    pub reseeds: u64,
}

/// The NMPC controller.
pub struct Nmpc {
    params: Params,
    cfg: NmpcConfig,
    target: Target,
    mode: WeightMode,
    z: Vec<AugState>,
    w: Vec<f64>,
    qp: StageQp<5, 1>,
    sol: QpSolution<5, 1>,
    solver: Box<dyn QpSolver<5, 1>>,
    u_applied: f64,
    initialized: bool,
    prepared: bool,
    stats: NmpcStats,
}

/// Residual ρ(z) and its Jacobian for a target.
fn residual(z: &AugState, t: &Target, link2: Link2Angle) -> ([f64; 7], [[f64; 5]; 7]) {
    let (a2, a2_ref, d1) = match link2 {
        Link2Angle::Absolute => (z[0] + z[2], t.phi1 + t.phi2, 1.0),
        Link2Angle::Relative => (z[2], t.phi2, 0.0),
    };
    let (s1, c1) = z[0].sin_cos();
    let (s2, c2) = a2.sin_cos();
    let r = [
        c1 - t.phi1.cos(),
        s1 - t.phi1.sin(),
        z[1],
        c2 - a2_ref.cos(),
        s2 - a2_ref.sin(),
        z[3],
        z[4] - t.u_ref,
    ];
    let mut j = [[0.0; 5]; 7];
    j[0][0] = -s1;
    j[1][0] = c1;
    j[2][1] = 1.0;
    j[3][0] = -s2 * d1;
    j[3][2] = -s2;
    j[4][0] = c2 * d1;
    j[4][2] = c2;
    j[5][3] = 1.0;
    j[6][4] = 1.0;
    (r, j)
}

/// Gauss–Newton Hessian JᵀWJ and gradient JᵀWρ.
fn gauss_newton(
    r: &[f64; 7],
    j: &[[f64; 5]; 7],
    wts: &[f64; 7],
) -> (SMatrix<f64, 5, 5>, SVector<f64, 5>) {
    let mut h = SMatrix::<f64, 5, 5>::zeros();
    let mut g = SVector::<f64, 5>::zeros();
    for m in 0..7 {
        if wts[m] == 0.0 {
            continue;
        }
        for a in 0..5 {
            if j[m][a] == 0.0 {
                continue;
            }
            g[a] += j[m][a] * wts[m] * r[m];
            for b in 0..5 {
                h[(a, b)] += j[m][a] * wts[m] * j[m][b];
            }
        }
    }
    (h, g)
}

/// Estimates beyond this magnitude (rad, rad/s) are rejected like non-finite ones.
const MAX_PLAUSIBLE: f64 = 1e4;
/// An estimate this far from the predicted state re-seeds the plan [rad, rad/s].
const JUMP_ANGLE: f64 = 1.0;
const JUMP_VELOCITY: f64 = 10.0;

fn nearest(angle: f64, reference: f64) -> f64 {
    reference + wrap_pi(angle - reference)
}

impl Nmpc {
    pub fn new(params: Params, cfg: NmpcConfig) -> Result<Self, ConfigError> {
        cfg.validate("nmpc")?;
        params.check()?;
        let n = cfg.horizon;
        let solver = qp_solver(cfg.qp_solver, n);
        Ok(Self {
            params,
            cfg,
            target: Target::upright(),
            mode: WeightMode::Swing,
            z: vec![[0.0; 5]; n + 1],
            w: vec![0.0; n],
            qp: StageQp::new(n),
            sol: QpSolution::new(n),
            solver,
            u_applied: 0.0,
            initialized: false,
            prepared: false,
            stats: NmpcStats::default(),
        })
    }

    /// Takes over the running state of `old` (a controller of the same plant, built for
    /// another configuration): target, weight mode, applied torque, counters and the plan.
    /// The plan is the warm start of a live reconfiguration (issue 15): a shorter horizon keeps
    /// the first N' intervals of the old plan, a longer one keeps all of them and extends the
    /// tail by holding the last torque (rate 0, as [`Nmpc::prepare`]'s shift does), rolled out
    /// with the model. The next feedback re-linearizes (new weights) at that plan: no reseed.
    /// An old controller without a plan leaves this one cold (it seeds at the next feedback).
    /// No allocation: both plans are sized already.
    pub fn warm_from(&mut self, old: &Nmpc) {
        self.target = old.target;
        self.mode = old.mode;
        self.u_applied = old.u_applied;
        self.stats = old.stats;
        self.prepared = false;
        self.initialized = old.initialized;
        if !old.initialized {
            return;
        }
        let n = self.cfg.horizon;
        let keep = n.min(old.cfg.horizon);
        self.z[..=keep].copy_from_slice(&old.z[..=keep]);
        self.w[..keep].copy_from_slice(&old.w[..keep]);
        for k in keep..n {
            self.w[k] = 0.0;
            let (zn, _, _) = shoot(&self.params, &self.z[k], 0.0, self.cfg.ts, 1);
            self.z[k + 1] = zn;
        }
        if !self.z.iter().flatten().all(|v| v.is_finite()) {
            self.initialized = false;
        }
    }

    /// Replaces the QP solver (e.g. to compare solvers on the same run).
    pub fn with_solver(mut self, solver: Box<dyn QpSolver<5, 1>>) -> Self {
        self.solver = solver;
        self
    }

    pub fn config(&self) -> &NmpcConfig {
        &self.cfg
    }

    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    pub fn stats(&self) -> NmpcStats {
        self.stats
    }

    pub fn mode(&self) -> WeightMode {
        self.mode
    }

    pub fn target(&self) -> Target {
        self.target
    }

    /// The predicted trajectory `z̄_0..z̄_N` (after the last feedback).
    pub fn trajectory(&self) -> &[AugState] {
        &self.z
    }

    /// The QP of the last feedback phase (with its initial value), for diagnostics and for
    /// solving it with another solver.
    pub fn last_qp(&self) -> &StageQp<5, 1> {
        &self.qp
    }

    /// First-stage feedback gain `K = ∂u/∂ẑ` of the torque for the next interval with respect
    /// to the embedded state `ẑ = [x̂, u_prev]`, from the last QP's linearization with its
    /// bounds left out (an unconstrained Riccati recursion, allocation-free). A loop faster
    /// than Ts_mpc answers with `u + K·(ẑ(t) − ẑ_plan(t))` between solves.
    pub fn feedback_gain(&self) -> [f64; 5] {
        let n = self.cfg.horizon;
        let mut p = self.qp.stages[n].q_xx;
        let mut k0 = SMatrix::<f64, 1, 5>::zeros();
        for k in (0..n).rev() {
            let st = &self.qp.stages[k];
            let pb = p * st.b;
            let rbar = st.r_uu + st.b.transpose() * pb;
            let sbar = st.s_ux + pb.transpose() * st.a;
            let r = rbar[(0, 0)];
            if !(r.is_finite() && r > 0.0) {
                return [0.0; 5];
            }
            let kmat = -sbar / r;
            let acl = st.a + st.b * kmat;
            let ks = kmat.transpose() * st.s_ux;
            let pn = st.q_xx
                + kmat.transpose() * st.r_uu * kmat
                + ks
                + ks.transpose()
                + acl.transpose() * p * acl;
            p = 0.5 * (pn + pn.transpose());
            k0 = kmat;
        }
        let mut g = [0.0; 5];
        for (i, gi) in g.iter_mut().enumerate() {
            *gi = self.cfg.ts * k0[(0, i)] + if i == 4 { 1.0 } else { 0.0 };
            if !gi.is_finite() {
                return [0.0; 5];
            }
        }
        g
    }

    /// The predicted rates `w̄_0..w̄_{N−1}`.
    pub fn rates(&self) -> &[f64] {
        &self.w
    }

    /// New target: takes effect at the next `prepare`; the weights restart from the swing set.
    /// The model the plan is predicted and linearised with from the next solve on (an
    /// identified model, `controller.reswing.adapt_model`); an invalid one is refused.
    pub fn set_params(&mut self, params: Params) -> Result<(), ConfigError> {
        params.check()?;
        self.params = params;
        Ok(())
    }

    pub fn set_target(&mut self, target: Target) {
        if target != self.target {
            self.target = target;
            self.mode = WeightMode::Swing;
            self.prepared = false;
        }
    }

    /// The torque actually applied over the last interval, if it differs from what this
    /// controller sent (saturation by the driver, another law was active).
    pub fn set_applied_torque(&mut self, u: f64) {
        if u.is_finite() {
            self.u_applied = u;
        }
    }

    /// Forgets the plan; the next feedback re-seeds it from the estimate.
    pub fn reset(&mut self) {
        self.initialized = false;
        self.prepared = false;
        self.mode = WeightMode::Swing;
    }

    /// First guess from `x`: a rollout holding `initial_push` (in the direction that moves
    /// towards the target in φ1, or +) for `initial_push_time`, then the target torque.
    fn seed(&mut self, x: &State) {
        let ts = self.cfg.ts;
        let n = self.cfg.horizon;
        let push_steps = (self.cfg.initial_push_time / ts).round() as usize;
        let dir = if wrap_pi(self.target.phi1 - x[0]) < 0.0 {
            -1.0
        } else {
            1.0
        };
        let lim = self.cfg.torque_limit;
        self.z[0] = [x[0], x[1], x[2], x[3], self.u_applied.clamp(-lim, lim)];
        for k in 0..n {
            let u_next = if k < push_steps {
                dir * self.cfg.initial_push
            } else {
                self.target.u_ref.clamp(-lim, lim)
            };
            let w = (u_next - self.z[k][4]) / ts;
            if let Some(r) = self.cfg.rate_limit {
                self.w[k] = w.clamp(-r, r);
            } else {
                self.w[k] = w;
            }
            let (zn, _, _) = shoot(&self.params, &self.z[k], self.w[k], ts, 1);
            self.z[k + 1] = zn;
        }
        self.initialized = true;
    }

    fn shift(&mut self) {
        let n = self.cfg.horizon;
        self.z.rotate_left(1);
        self.w.rotate_left(1);
        self.w[n - 1] = 0.0;
        let (zn, _, _) = shoot(&self.params, &self.z[n - 1], 0.0, self.cfg.ts, 1);
        self.z[n] = zn;
    }

    fn update_mode(&mut self) {
        let z = &self.z[0];
        let t = &self.target;
        let e1 = wrap_pi(z[0] - t.phi1).abs();
        let e2 = match self.cfg.link2_angle {
            Link2Angle::Absolute => wrap_pi(z[0] + z[2] - t.phi1 - t.phi2).abs(),
            Link2Angle::Relative => wrap_pi(z[2] - t.phi2).abs(),
        };
        let e = e1.max(e2);
        self.mode = match self.mode {
            WeightMode::Swing if e < self.cfg.switch_radius => WeightMode::Balance,
            WeightMode::Balance if e > self.cfg.switch_exit_radius => WeightMode::Swing,
            m => m,
        };
    }

    fn weights(&self) -> WeightSet {
        match self.mode {
            WeightMode::Swing => self.cfg.swing,
            WeightMode::Balance => self.cfg.balance,
        }
    }

    /// Linearizes at the current trajectory and fills the QP (all but x0).
    #[allow(clippy::needless_range_loop)]
    fn linearize(&mut self) {
        let n = self.cfg.horizon;
        let ts = self.cfg.ts;
        let ws = self.weights();
        let term = ws.terminal_weights();
        let lim = self.cfg.torque_limit;
        for k in 0..=n {
            let zk = self.z[k];
            let (r, j) = residual(&zk, &self.target, self.cfg.link2_angle);
            let (h, g) = gauss_newton(&r, &j, if k < n { &ws.q } else { &term });
            let st = &mut self.qp.stages[k];
            st.q_xx = h;
            st.q = g;
            // Bounds on stages 1..N (stage 0 is fixed by the initial value).
            let mut lb = SVector::<f64, 5>::repeat(f64::NEG_INFINITY);
            let mut ub = SVector::<f64, 5>::repeat(f64::INFINITY);
            // A trajectory outside a bound (an estimate beyond the φ1 bounds, a torque from
            // another law above the limit) only has to stop violating it further: Δ = 0 stays
            // feasible. The torque sent is clamped to the limit in any case.
            if k > 0 {
                lb[4] = (-lim - zk[4]).min(0.0);
                ub[4] = (lim - zk[4]).max(0.0);
                if let Some([lo, hi]) = self.cfg.phi1_bounds {
                    lb[0] = (lo - zk[0]).min(0.0);
                    ub[0] = (hi - zk[0]).max(0.0);
                }
            }
            st.x_lb = lb;
            st.x_ub = ub;
            if k < n {
                let (zn, a, b) = shoot(&self.params, &zk, self.w[k], ts, 1);
                st.a = a;
                st.b = SMatrix::<f64, 5, 1>::from_column_slice(b.as_slice());
                for i in 0..5 {
                    st.c[i] = zn[i] - self.z[k + 1][i];
                }
                st.r_uu[(0, 0)] = ws.r;
                st.r[0] = ws.r * self.w[k];
                st.s_ux = SMatrix::zeros();
                if let Some(rl) = self.cfg.rate_limit {
                    st.u_lb[0] = (-rl - self.w[k]).min(0.0);
                    st.u_ub[0] = (rl - self.w[k]).max(0.0);
                } else {
                    st.u_lb[0] = f64::NEG_INFINITY;
                    st.u_ub[0] = f64::INFINITY;
                }
            }
        }
        // With R = 0 the rate direction needs a floor to keep the reduced Hessian definite.
        if ws.r == 0.0 {
            for st in self.qp.stages.iter_mut().take(n) {
                st.r_uu[(0, 0)] = 1e-8;
            }
        }
    }

    /// Preparation phase: shift the previous solution, pick the weight set, linearize.
    pub fn prepare(&mut self) {
        if !self.initialized {
            return;
        }
        self.shift();
        self.update_mode();
        self.linearize();
        self.prepared = true;
    }

    /// Preparation without the shift (iterating on a fixed problem, e.g. full SQP).
    pub fn prepare_in_place(&mut self) {
        if !self.initialized {
            return;
        }
        self.linearize();
        self.prepared = true;
    }

    fn jumped(&self, x_hat: &State) -> bool {
        let z0 = &self.z[0];
        wrap_pi(x_hat[0] - z0[0]).abs() > JUMP_ANGLE
            || wrap_pi(x_hat[2] - z0[2]).abs() > JUMP_ANGLE
            || (x_hat[1] - z0[1]).abs() > JUMP_VELOCITY
            || (x_hat[3] - z0[3]).abs() > JUMP_VELOCITY
    }

    fn embed(&self, x_hat: &State) -> AugState {
        let z0 = &self.z[0];
        [
            nearest(x_hat[0], z0[0]),
            x_hat[1],
            nearest(x_hat[2], z0[2]),
            x_hat[3],
            self.u_applied,
        ]
    }

    /// Feedback phase: embeds the estimate, solves the QP, returns the torque for the next
    /// interval. The first call (or after [`reset`](Self::reset), or when the estimate is more
    /// than 1 rad / 10 rad/s from the prediction) seeds and linearizes first. A non-finite or
    /// implausible (|·| ≥ 1e4) estimate keeps the plan and reports `NonFiniteData`.
    pub fn feedback(&mut self, x_hat: &State) -> Plan {
        let lim = self.cfg.torque_limit;
        let plausible = x_hat
            .iter()
            .all(|v| v.is_finite() && v.abs() < MAX_PLAUSIBLE);
        if !plausible {
            self.stats.failures += 1;
            let u = if self.initialized { self.z[1][4] } else { 0.0 };
            let u = if u.is_finite() {
                u.clamp(-lim, lim)
            } else {
                0.0
            };
            self.u_applied = u;
            return Plan {
                u,
                qp_iterations: 0,
                error: Some(QpError::NonFiniteData),
                mode: self.mode,
            };
        }
        if self.initialized && self.jumped(x_hat) {
            // The estimate is far from the prediction (a jump, a hand-over from another law):
            // one linearized step from the old plan would be meaningless; start over.
            self.stats.reseeds += 1;
            self.initialized = false;
        }
        if !self.initialized {
            self.seed(x_hat);
            self.update_mode();
            self.prepared = false;
        }
        if !self.prepared {
            self.linearize();
        }
        self.prepared = false;
        let ze = self.embed(x_hat);
        let mut dz0 = SVector::<f64, 5>::zeros();
        for i in 0..5 {
            dz0[i] = ze[i] - self.z[0][i];
        }
        self.qp.x0 = Some(dz0);
        self.stats.solves += 1;
        match self.solver.solve(&self.qp, &mut self.sol) {
            Ok(st) => {
                let n = self.cfg.horizon;
                for k in 0..=n {
                    for i in 0..5 {
                        self.z[k][i] += self.sol.x[k][i];
                    }
                    if k < n {
                        self.w[k] += self.sol.u[k][0];
                    }
                }
                self.z[0] = ze;
                self.stats.qp_iterations_total += st.iterations as u64;
                self.stats.qp_iterations_max = self.stats.qp_iterations_max.max(st.iterations);
                let u = self.z[0][4] + self.cfg.ts * self.w[0];
                let u = crate::laws::finite_within(u, lim);
                self.u_applied = u;
                Plan {
                    u,
                    qp_iterations: st.iterations,
                    error: None,
                    mode: self.mode,
                }
            }
            Err(e) => {
                self.stats.failures += 1;
                // Keep the (shifted) plan's inputs, re-simulated from the embedded state so
                // the next linearization starts consistent with the estimate.
                self.z[0] = ze;
                for k in 0..self.cfg.horizon {
                    if let Some(r) = self.cfg.rate_limit {
                        self.w[k] = self.w[k].clamp(-r, r);
                    }
                    let next = shoot(&self.params, &self.z[k], self.w[k], self.cfg.ts, 1).0;
                    self.z[k + 1] = next;
                }
                if !self.z.iter().flatten().all(|v| v.is_finite()) {
                    // Nothing usable: start over from the estimate at the next feedback.
                    self.initialized = false;
                }
                let u = self.z[1][4];
                let u = crate::laws::finite_within(u, lim);
                self.u_applied = u;
                Plan {
                    u,
                    qp_iterations: 0,
                    error: Some(e),
                    mode: self.mode,
                }
            }
        }
    }

    /// Full SQP on the current problem (no shift) from estimate `x_hat`: Gauss–Newton steps
    /// until the step is below `tol` (∞-norm). Returns the number of SQP iterations.
    /// The applied torque is not advanced (the problem stays fixed).
    pub fn solve_sqp(
        &mut self,
        x_hat: &State,
        max_iter: usize,
        tol: f64,
    ) -> Result<usize, QpError> {
        let u_keep = self.u_applied;
        for it in 0..max_iter {
            self.u_applied = u_keep;
            self.prepare_in_place();
            let plan = self.feedback(x_hat);
            if let Some(e) = plan.error {
                self.u_applied = u_keep;
                return Err(e);
            }
            let step = self
                .sol
                .x
                .iter()
                .map(|v| v.amax())
                .chain(self.sol.u.iter().map(|v| v.amax()))
                .fold(0.0, f64::max);
            if step < tol {
                self.u_applied = u_keep;
                return Ok(it + 1);
            }
        }
        self.u_applied = u_keep;
        Err(QpError::MaxIterations {
            iterations: max_iter,
        })
    }
}
