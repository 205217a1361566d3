//! Search of PFL throw gains: simulate the PFL throw from the exact start equilibrium, score by
//! the deepest W of the target equilibrium reached within the horizon under a torque cap, refine
//! the best grid points by a pattern search in log-gain space.

use crate::laws::lqr::Lqr;
use crate::laws::pfl::{pfl_torque, PflGains};
use crate::laws::throw::ThrowSchedule;
use crate::model::energy::w;
use crate::model::integrate::rk4_step;
use crate::model::{Equilibrium, Params};

/// One throw search problem.
#[derive(Debug, Clone)]
pub struct ThrowSearch {
    pub from: Equilibrium,
    pub to: Equilibrium,
    /// Link-1 references to try, relative to the start's φ1.
    pub ref_offsets: Vec<f64>,
    pub horizon_s: f64,
    /// Largest |u| the nominal may use.
    pub torque_cap: f64,
    /// Sets {W_e < c} the nominal must never enter: passing through them would make the
    /// supervisor abandon the throw (rule 1) or re-route it (rule 11).
    pub avoid: Vec<(Equilibrium, f64)>,
}

/// The best throw found.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrowCandidate {
    pub schedule: ThrowSchedule,
    pub min_w: f64,
    pub peak_torque: f64,
    pub landing_time_s: f64,
}

/// Catch phase appended to the nominal after the landing [s].
pub(crate) const CATCH_TAIL_S: f64 = 1.0;

struct Score {
    min_w: f64,
    step: usize,
    peak: f64,
}

impl ThrowSearch {
    fn score(&self, p: &Params, ts: f64, gains: &PflGains, offset: f64) -> Option<Score> {
        let mut x = self.from.state();
        let reference = x[0] + offset;
        let n = (self.horizon_s / ts) as usize;
        let mut best = Score {
            min_w: f64::INFINITY,
            step: 0,
            peak: 0.0,
        };
        for k in 0..n {
            let u = pfl_torque(p, &x, gains, reference);
            if !u.is_finite() || u.abs() > self.torque_cap {
                return None;
            }
            best.peak = best.peak.max(u.abs());
            x = rk4_step(p, &x, u, [0.0; 2], ts);
            if self.avoid.iter().any(|&(eq, c)| w(p, eq, &x) < c) {
                return None;
            }
            let wt = w(p, self.to, &x);
            if wt < best.min_w {
                best.min_w = wt;
                best.step = k + 1;
            }
        }
        Some(best)
    }

    /// Grid over (J_P, J_D, reference) then pattern-search refinement; the winning gains are
    /// recorded into a schedule: PFL up to the landing, then `catch` on the nominal.
    pub fn run(&self, p: &Params, ts: f64, catch: &Lqr) -> Option<ThrowCandidate> {
        let jps: Vec<f64> = (0..14).map(|i| 5.0 * 1.35f64.powi(i)).collect();
        let jds: Vec<f64> = (0..12).map(|i| 0.5 * 1.45f64.powi(i)).collect();
        let mut ranked: Vec<(f64, f64, f64, f64)> = Vec::new(); // (min_w, jp, jd, offset)
        for &offset in &self.ref_offsets {
            for &jp in &jps {
                for &jd in &jds {
                    if let Some(s) = self.score(p, ts, &PflGains { jp, jd }, offset) {
                        ranked.push((s.min_w, jp, jd, offset));
                    }
                }
            }
        }
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<(f64, f64, f64, f64)> = None;
        for &(w0, jp0, jd0, offset) in ranked.iter().take(4) {
            let (mut lp, mut ld, mut wbest) = (jp0.ln(), jd0.ln(), w0);
            let mut step = 0.15;
            while step > 0.002 {
                let mut improved = false;
                for (dp, dd) in [(step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)] {
                    let g = PflGains {
                        jp: (lp + dp).exp(),
                        jd: (ld + dd).exp(),
                    };
                    if let Some(s) = self.score(p, ts, &g, offset) {
                        if s.min_w < wbest {
                            wbest = s.min_w;
                            lp += dp;
                            ld += dd;
                            improved = true;
                        }
                    }
                }
                if !improved {
                    step *= 0.5;
                }
            }
            if best.map_or(true, |b| wbest < b.0) {
                best = Some((wbest, lp.exp(), ld.exp(), offset));
            }
        }
        let (_, jp, jd, offset) = best?;
        let gains = PflGains { jp, jd };
        let s = self.score(p, ts, &gains, offset)?;
        // Record: PFL up to the landing, then the target's catch law on the nominal.
        let mut x = self.from.state();
        let reference = x[0] + offset;
        let tail = (CATCH_TAIL_S / ts) as usize;
        let mut torque = Vec::with_capacity(s.step + tail);
        for k in 0..s.step + tail {
            let u = if k < s.step {
                pfl_torque(p, &x, &gains, reference)
            } else {
                catch.torque(&x).clamp(-self.torque_cap, self.torque_cap)
            };
            torque.push(u);
            x = rk4_step(p, &x, u, [0.0; 2], ts);
        }
        let peak = torque.iter().fold(0.0f64, |m, u| m.max(u.abs()));
        Some(ThrowCandidate {
            schedule: ThrowSchedule {
                from: self.from,
                to: self.to,
                ts,
                gains,
                phi1_ref_offset: offset,
                landing_step: s.step,
                torque,
            },
            min_w: s.min_w,
            peak_torque: peak,
            landing_time_s: s.step as f64 * ts,
        })
    }
}
