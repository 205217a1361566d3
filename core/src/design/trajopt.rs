//! Minimum-time throws by trajectory optimization (issue 13).
//!
//! **Transcription.** Direct multiple shooting on the full model, on the OCP pieces the NMPC
//! uses ([`crate::mpc::ocp`]): the rate-augmented state `z = [x, u]`, input `w = u̇`, and the
//! shooting map of one interval. An interval is `m` controller samples long (`m = round(0.01 s /
//! Ts)`, at least 1) with the torque held over it and integrated by `m` RK4 steps of Ts — so the
//! optimized torque, resampled to Ts by a zero-order hold, replays *exactly* the trajectory that
//! was optimized, with the plant's own integrator.
//!
//! **Problem for N intervals.** `min Σ ½ R_u u_k² + ½ R_w w_k² + ½ ρ (x_N − e)ᵀ P̂ (x_N − e)`
//! s.t. the shooting equations, `x_0` = the start equilibrium with `u_0 = 0`, `|u_k| ≤ cap`
//! (default 70 % of the limit) on every applied torque, optionally `|w_k| ≤ rate`. `e` is the
//! target equilibrium (the 2π-equivalent nearest the guess's end), `P̂` the target's catch-law
//! Riccati matrix normalized to unit largest entry, `ρ` large: the terminal condition is a stiff
//! penalty, and a solution counts only if its replay at Ts ends with `W_target ≤ ½ c_target`
//! (inside the catch set with margin), never enters an avoided set and keeps the torque bound.
//!
//! **SQP.** Gauss–Newton (the cost is quadratic, so its Hessian is exact) with the QP of every
//! iteration solved through the [`QpSolver`] trait (Riccati IPM by default, clarabel as the
//! reference) and a backtracking line search on `cost + μ‖defects‖₁`.
//!
//! **Minimum time.** Fixed interval length, free N: bisection on N between the PFL nominal's
//! landing (the first guess, feasible as a PFL throw) and a fifth of it. Every N is tried from
//! several initial guesses: the PFL nominal time-scaled onto N intervals, and the shortest
//! feasible solution found so far time-scaled likewise. If the optimization finds nothing that
//! passes the checks, the caller keeps the PFL throw — the result is never worse than today's.

#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

use super::search::{ThrowCandidate, CATCH_TAIL_S};
use crate::laws::lqr::Lqr;
use crate::laws::throw::ThrowSchedule;
use crate::model::energy::w;
use crate::model::integrate::rk4_step;
use crate::model::{Equilibrium, Params, State};
use crate::mpc::ocp::{qp_solver, shoot, AugState};
use crate::mpc::qp::{QpSolution, QpSolver, StageQp};
use crate::mpc::QpSolverKind;
use nalgebra::{SMatrix, SVector};
use std::f64::consts::TAU;

/// One throw optimization problem.
#[derive(Debug, Clone)]
pub struct ThrowOpt {
    pub from: Equilibrium,
    pub to: Equilibrium,
    /// Largest |u| of the nominal [N·m].
    pub torque_cap: f64,
    /// Optional bound on |u̇| [N·m/s].
    pub rate_limit: Option<f64>,
    /// Bound on the joint speeds |φ̇1|, |φ̇2| along the nominal [rad/s] (the observers saturate
    /// their velocity estimates; a nominal beyond that cannot be tracked).
    pub velocity_limit: f64,
    /// Length of a shooting interval [s] (rounded to a multiple of Ts).
    pub interval_s: f64,
    /// The target's catch threshold c (W_target < c is the catch set).
    pub target_threshold: f64,
    /// The nominal must end with W_target ≤ `terminal_fraction` · c.
    pub terminal_fraction: f64,
    /// Sets {W_e < c} the nominal must never enter (see [`super::ThrowSearch::avoid`]).
    pub avoid: Vec<(Equilibrium, f64)>,
    pub solver: QpSolverKind,
}

/// Weights of the OCP (see the module documentation).
const R_U: f64 = 1e-3;
const R_W: f64 = 1e-7;
const RHO: f64 = 1e4;
/// ℓ1 weight of the defects in the line search merit.
const MU: f64 = 1e4;
const MAX_SQP: usize = 60;
/// λ of the energy-removal rollouts that seed a throw down the PFL search could not find.
const REMOVAL_GAINS: [f64; 3] = [0.5, 1.0, 2.0];
/// Longest energy-removal rollout [s].
const ROLLOUT_S: f64 = 4.0;

/// A trajectory on a uniform grid: states at `t = j·dt` and the torque held over each step.
struct Source {
    dt: f64,
    x: Vec<State>,
    u: Vec<f64>,
}

impl Source {
    fn duration(&self) -> f64 {
        self.u.len() as f64 * self.dt
    }
    fn state_at(&self, t: f64) -> State {
        let s = (t / self.dt).clamp(0.0, self.u.len() as f64);
        let j = (s.floor() as usize).min(self.u.len().saturating_sub(1));
        let f = s - j as f64;
        let a = self.x[j];
        let b = self.x[(j + 1).min(self.x.len() - 1)];
        std::array::from_fn(|i| a[i] + f * (b[i] - a[i]))
    }
    fn torque_at(&self, t: f64) -> f64 {
        let j = ((t / self.dt).floor().max(0.0) as usize).min(self.u.len().saturating_sub(1));
        self.u.get(j).copied().unwrap_or(0.0)
    }
}

/// A solution of the OCP for N intervals.
struct Solution {
    z: Vec<AugState>,
    w: Vec<f64>,
}

impl ThrowOpt {
    fn substeps(&self, ts: f64) -> usize {
        ((self.interval_s / ts).round() as usize).max(1)
    }

    /// The source time-scaled onto `n` intervals of `h`.
    fn guess(&self, src: &Source, n: usize, h: f64) -> Solution {
        let s = src.duration() / (n as f64 * h);
        let mut z = vec![[0.0; 5]; n + 1];
        let mut wv = vec![0.0; n];
        for k in 0..=n {
            let x = src.state_at(k as f64 * h * s);
            z[k] = [x[0], x[1] * s, x[2], x[3] * s, 0.0];
        }
        z[0] = self.start();
        for k in 0..n {
            let v = src
                .torque_at((k as f64 + 0.5) * h * s)
                .clamp(-self.torque_cap, self.torque_cap);
            z[k + 1][4] = v;
            wv[k] = (v - z[k][4]) / h;
        }
        Solution { z, w: wv }
    }

    fn start(&self) -> AugState {
        let e = self.from.state();
        [e[0], e[1], e[2], e[3], 0.0]
    }

    /// Cost and ℓ1 defect norm of a trajectory.
    fn merit(
        &self,
        p: &Params,
        sol: &Solution,
        e: &State,
        ph: &SMatrix<f64, 4, 4>,
        h: f64,
        m: usize,
    ) -> (f64, f64) {
        let n = sol.w.len();
        let mut cost = 0.0;
        let mut defect = 0.0;
        for k in 0..n {
            let zk = &sol.z[k];
            cost += 0.5 * R_U * zk[4] * zk[4] + 0.5 * R_W * sol.w[k] * sol.w[k];
            let (zn, _, _) = shoot(p, zk, sol.w[k], h, m);
            for i in 0..5 {
                defect += (zn[i] - sol.z[k + 1][i]).abs();
            }
        }
        let zn = &sol.z[n];
        let d = SVector::<f64, 4>::from_fn(|i, _| zn[i] - e[i]);
        cost += 0.5 * R_U * zn[4] * zn[4] + 0.5 * RHO * d.dot(&(ph * d));
        (cost, defect)
    }

    /// SQP from `sol` for its N; `Some` if it converged to a dynamically consistent trajectory.
    #[allow(clippy::needless_range_loop)]
    fn sqp(
        &self,
        p: &Params,
        mut sol: Solution,
        e: &State,
        ph: &SMatrix<f64, 4, 4>,
        h: f64,
        ts: f64,
        m: usize,
    ) -> Option<(Solution, Vec<f64>, f64)> {
        let n = sol.w.len();
        let mut solver: Box<dyn QpSolver<5, 1>> = qp_solver(self.solver, n);
        let mut qp = StageQp::<5, 1>::new(n);
        qp.x0 = Some(SVector::zeros());
        let mut step = QpSolution::<5, 1>::new(n);
        let cap = self.torque_cap;
        let mut lambda = 1e-2;
        for _ in 0..MAX_SQP {
            for k in 0..=n {
                let zk = sol.z[k];
                let st = &mut qp.stages[k];
                st.q_xx = SMatrix::zeros();
                st.q = SVector::zeros();
                st.q_xx[(4, 4)] = R_U;
                st.q[4] = R_U * zk[4];
                if k == n {
                    let d = SVector::<f64, 4>::from_fn(|i, _| zk[i] - e[i]);
                    let g = ph * d * RHO;
                    for i in 0..4 {
                        st.q[i] = g[i];
                        for j in 0..4 {
                            st.q_xx[(i, j)] = RHO * ph[(i, j)];
                        }
                    }
                }
                if k > 0 {
                    st.x_lb[4] = (-cap - zk[4]).min(0.0);
                    st.x_ub[4] = (cap - zk[4]).max(0.0);
                    for i in [1, 3] {
                        st.x_lb[i] = (-self.velocity_limit - zk[i]).min(0.0);
                        st.x_ub[i] = (self.velocity_limit - zk[i]).max(0.0);
                    }
                }
                if k < n {
                    let (zn, a, b) = shoot(p, &zk, sol.w[k], h, m);
                    st.a = a;
                    st.b = SMatrix::<f64, 5, 1>::from_column_slice(b.as_slice());
                    for i in 0..5 {
                        st.c[i] = zn[i] - sol.z[k + 1][i];
                    }
                    st.r_uu[(0, 0)] = R_W;
                    st.r[0] = R_W * sol.w[k];
                    if let Some(rl) = self.rate_limit {
                        st.u_lb[0] = (-rl - sol.w[k]).min(0.0);
                        st.u_ub[0] = (rl - sol.w[k]).max(0.0);
                    }
                }
            }
            // Levenberg–Marquardt: a proximal term λ‖Δ‖² on every node keeps the Gauss–Newton
            // step where the linearization holds; λ adapts to the merit's decrease.
            let base: Vec<(SMatrix<f64, 5, 5>, SMatrix<f64, 1, 1>)> =
                qp.stages.iter().map(|st| (st.q_xx, st.r_uu)).collect();
            let (c0, d0) = self.merit(p, &sol, e, ph, h, m);
            let m0 = c0 + MU * d0;
            let mut accepted = None;
            while lambda <= 1e9 {
                for (st, (qb, rb)) in qp.stages.iter_mut().zip(&base) {
                    st.q_xx = qb + SMatrix::<f64, 5, 5>::identity() * lambda;
                    st.r_uu = rb + SMatrix::<f64, 1, 1>::identity() * (lambda * h * h);
                }
                if solver.solve(&qp, &mut step).is_ok() {
                    let trial = Solution {
                        z: (0..=n)
                            .map(|k| std::array::from_fn(|i| sol.z[k][i] + step.x[k][i]))
                            .collect(),
                        w: (0..n).map(|k| sol.w[k] + step.u[k][0]).collect(),
                    };
                    let (c1, d1) = self.merit(p, &trial, e, ph, h, m);
                    if c1 + MU * d1 < m0 {
                        accepted = Some((trial, c1, d1));
                        lambda = (lambda * 0.3).max(1e-9);
                        break;
                    }
                }
                lambda *= 5.0;
            }
            let Some((trial, _c1, d1)) = accepted else {
                break;
            };
            sol = trial;
            let size = step
                .x
                .iter()
                .map(|v| v.amax())
                .chain(step.u.iter().map(|v| v.amax() * h))
                .fold(0.0, f64::max);
            if !sol.z.iter().flatten().all(|v| v.is_finite()) {
                return None;
            }
            // Dynamically consistent: done as soon as the replay at Ts passes the checks.
            if d1 < 1e-6 {
                if let Some((torque, wt)) = self.check(p, ts, m, &sol) {
                    return Some((sol, torque, wt));
                }
                if size < 1e-7 {
                    return None;
                }
            }
        }
        None
    }

    /// Replays the solution's torque at Ts from the exact start; the candidate if it passes.
    fn check(&self, p: &Params, ts: f64, m: usize, sol: &Solution) -> Option<(Vec<f64>, f64)> {
        let mut torque = Vec::with_capacity(sol.w.len() * m);
        for k in 0..sol.w.len() {
            let v = sol.z[k + 1][4];
            if !(v.abs() <= self.torque_cap + 1e-9) {
                return None;
            }
            torque.extend(std::iter::repeat(v.clamp(-self.torque_cap, self.torque_cap)).take(m));
        }
        let mut x = self.from.state();
        for &u in &torque {
            x = rk4_step(p, &x, u, [0.0; 2], ts);
            if x[1].abs().max(x[3].abs()) > 1.05 * self.velocity_limit {
                return None;
            }
            if self.avoid.iter().any(|&(eq, c)| w(p, eq, &x) < c) {
                return None;
            }
        }
        let wt = w(p, self.to, &x);
        (wt <= self.terminal_fraction * self.target_threshold).then_some((torque, wt))
    }

    /// Guesses for a throw down whose PFL nominal misses the rest set: the energy-removal law
    /// `u = −λ φ̇1` (κ_e, at the torque cap) from the start nudged by ±0.01 rad on link 2, for
    /// each λ in [`REMOVAL_GAINS`], replayed at Ts until it is inside the target set with margin
    /// (at most [`ROLLOUT_S`]); the fastest first. Dynamically consistent, so the SQP starts
    /// without defects and only has to shorten it.
    fn rollouts(&self, p: &Params, ts: f64) -> Vec<(Source, State)> {
        if self.to != Equilibrium::Rest {
            return Vec::new();
        }
        let goal = self.terminal_fraction * self.target_threshold;
        let mut out: Vec<(f64, Source, State)> = Vec::new();
        for lambda in REMOVAL_GAINS {
            for nudge in [0.01, -0.01] {
                let mut x = self.from.state();
                x[2] += nudge;
                let (mut xs, mut us) = (vec![x], Vec::new());
                for k in 0..(ROLLOUT_S / ts) as usize {
                    let u = (-lambda * x[1]).clamp(-self.torque_cap, self.torque_cap);
                    x = rk4_step(p, &x, u, [0.0; 2], ts);
                    xs.push(x);
                    us.push(u);
                    if w(p, self.to, &x) < goal {
                        let t = self.to.state();
                        let e: State = [
                            t[0] + TAU * ((x[0] - t[0]) / TAU).round(),
                            0.0,
                            t[2] + TAU * ((x[2] - t[2]) / TAU).round(),
                            0.0,
                        ];
                        out.push((
                            (k + 1) as f64 * ts,
                            Source {
                                dt: ts,
                                x: xs,
                                u: us,
                            },
                            e,
                        ));
                        break;
                    }
                    if !x.iter().all(|v| v.is_finite()) {
                        break;
                    }
                }
            }
        }
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out.into_iter().map(|(_, s, e)| (s, e)).collect()
    }

    /// Minimum-time throw from the PFL candidate `pfl` (see the module documentation); `None`
    /// if no optimized trajectory passes the checks.
    pub fn run(
        &self,
        p: &Params,
        ts: f64,
        catch: &Lqr,
        pfl: &ThrowCandidate,
    ) -> Option<ThrowCandidate> {
        let m = self.substeps(ts);
        let h = m as f64 * ts;
        let sch = &pfl.schedule;
        let land = sch.landing_step.min(sch.torque.len()).max(1);
        let mut xs = vec![sch.from.state()];
        for &u in &sch.torque[..land] {
            let x = rk4_step(p, xs.last()?, u, [0.0; 2], ts);
            xs.push(x);
        }
        let pfl_src = Source {
            dt: ts,
            x: xs,
            u: sch.torque[..land].to_vec(),
        };
        // Terminal equilibrium: the 2π-equivalent of the target nearest the guess's end.
        let end = *pfl_src.x.last()?;
        let t = self.to.state();
        let e: State = [
            t[0] + TAU * ((end[0] - t[0]) / TAU).round(),
            0.0,
            t[2] + TAU * ((end[2] - t[2]) / TAU).round(),
            0.0,
        ];
        let pm = SMatrix::<f64, 4, 4>::from_fn(|i, j| catch.p[i][j]);
        let ph = pm / pm.amax().max(1e-12);

        // Initial guesses: the PFL nominal; where it does not reach the target set, also the
        // energy-removal rollouts of a throw down.
        let mut sources = vec![(pfl_src, e)];
        if pfl.min_w > self.target_threshold {
            sources.extend(self.rollouts(p, ts));
        }
        let n_pfl = land.div_ceil(m).max(2);
        let mut best: Option<(usize, Solution, Vec<f64>, f64, State)> = None;
        let try_n = |n: usize, best: &Option<(usize, Solution, Vec<f64>, f64, State)>| {
            let mut guesses: Vec<(Solution, State)> = Vec::new();
            if let Some((nb, sb, _, _, eb)) = best {
                let src = Source {
                    dt: h,
                    x: sb.z.iter().map(|z| [z[0], z[1], z[2], z[3]]).collect(),
                    u: (0..*nb).map(|k| sb.z[k + 1][4]).collect(),
                };
                guesses.push((self.guess(&src, n, h), *eb));
            }
            for (src, e) in &sources {
                guesses.push((self.guess(src, n, h), *e));
            }
            for (g, e) in guesses {
                let r = self.sqp(p, g, &e, &ph, h, ts, m);
                if let Some((s, torque, wt)) = r {
                    return Some((n, s, torque, wt, e));
                }
            }
            None
        };
        best = try_n(n_pfl, &best);
        let mut lo = (n_pfl / 5).max(2);
        let mut hi = n_pfl;
        if best.is_none() {
            // The PFL throw's duration did not pass the margin: allow a little longer, then
            // a range of durations (the PFL nominal may not come near the target at all).
            let n_try = [n_pfl + n_pfl / 4].into_iter().chain(
                [0.8, 1.2, 1.6, 2.0, 2.5, 3.0].map(|t: f64| ((t / h).round() as usize).max(2)),
            );
            for n in n_try {
                best = try_n(n, &best);
                if best.is_some() {
                    hi = n;
                    lo = n / 5;
                    break;
                }
            }
        }
        best.as_ref()?;
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            match try_n(mid, &best) {
                Some(b) => {
                    hi = mid;
                    best = Some(b);
                }
                None => lo = mid,
            }
        }
        let (_, _, mut torque, wt, _) = best?;
        let landing_step = torque.len();
        // Catch tail on the nominal, as the PFL search records it.
        let mut x = self.from.state();
        for &u in &torque {
            x = rk4_step(p, &x, u, [0.0; 2], ts);
        }
        for _ in 0..(CATCH_TAIL_S / ts) as usize {
            let u = catch.torque(&x).clamp(-self.torque_cap, self.torque_cap);
            torque.push(u);
            x = rk4_step(p, &x, u, [0.0; 2], ts);
        }
        let peak = torque.iter().fold(0.0f64, |a, u| a.max(u.abs()));
        Some(ThrowCandidate {
            schedule: ThrowSchedule {
                from: self.from,
                to: self.to,
                ts,
                gains: sch.gains,
                phi1_ref_offset: sch.phi1_ref_offset,
                landing_step,
                torque,
            },
            min_w: wt,
            peak_torque: peak,
            landing_time_s: landing_step as f64 * ts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::ThrowSearch;
    use crate::laws::lqr::LqrWeights;
    use crate::laws::throw::nominal_trajectory;
    use std::f64::consts::PI;

    fn p1_up(solver: QpSolverKind) -> (Params, ThrowCandidate, ThrowCandidate, ThrowOpt) {
        let p = Params::p1();
        let ts = 0.0005;
        let wts = LqrWeights {
            q: [13.0, 5.0, 5.0, 3.0],
            r: 1.0,
        };
        let up = Lqr::design(&p, 0.0, 0.0, ts, &wts).expect("DARE");
        let avoid = vec![
            (Equilibrium::UprightRest, 0.1),
            (Equilibrium::RestUpright, 0.1),
        ];
        let pfl = ThrowSearch {
            from: Equilibrium::Rest,
            to: Equilibrium::Upright,
            ref_offsets: vec![-PI],
            horizon_s: 3.0,
            torque_cap: 7.0,
            avoid: avoid.clone(),
        }
        .run(&p, ts, &up)
        .expect("PFL throw");
        let o = ThrowOpt {
            from: Equilibrium::Rest,
            to: Equilibrium::Upright,
            torque_cap: 7.0,
            rate_limit: None,
            velocity_limit: 30.0,
            interval_s: 0.01,
            target_threshold: 0.01,
            terminal_fraction: 0.5,
            avoid,
            solver,
        };
        let opt = o.run(&p, ts, &up, &pfl).expect("optimized throw");
        (p, pfl, opt, o)
    }

    #[test]
    fn optimized_throw_up_is_faster_and_meets_its_bounds() {
        let (p, pfl, opt, o) = p1_up(QpSolverKind::Riccati);
        // Never slower than the PFL nominal it started from (2.57 s on the P-1).
        assert!(
            opt.landing_time_s < 0.7 * pfl.landing_time_s,
            "{} vs {}",
            opt.landing_time_s,
            pfl.landing_time_s
        );
        let sch = &opt.schedule;
        assert!(sch.torque.iter().all(|u| u.abs() <= o.torque_cap + 1e-12));
        // Replayed at Ts from the exact start: inside the target set with margin at the
        // landing, speeds within the bound, no avoided set entered.
        let xs = nominal_trajectory(&p, sch);
        let land = xs[sch.landing_step];
        assert!(w(&p, Equilibrium::Upright, &land) <= 0.5 * o.target_threshold);
        for x in &xs[..=sch.landing_step] {
            assert!(x[1].abs().max(x[3].abs()) <= 1.05 * o.velocity_limit);
            for &(eq, c) in &o.avoid {
                assert!(w(&p, eq, x) >= c);
            }
        }
        // The catch tail holds it there.
        let end = xs.last().expect("nominal");
        assert!(w(&p, Equilibrium::Upright, end) < 0.1 * o.target_threshold);
    }

    #[test]
    fn riccati_and_clarabel_sqp_find_the_same_throw() {
        let (_, _, a, _) = p1_up(QpSolverKind::Riccati);
        let (_, _, b, _) = p1_up(QpSolverKind::Clarabel);
        assert!(
            (a.landing_time_s - b.landing_time_s).abs() <= 0.0201,
            "{} vs {}",
            a.landing_time_s,
            b.landing_time_s
        );
    }
}
