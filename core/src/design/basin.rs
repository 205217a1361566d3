//! Estimate of the basin of the saturated upright catch κ_u, in W_u levels: states are sampled on
//! level sets {W_u = c} and the closed loop (quantized encoders, the configured observer, the
//! torque limit) is run; the basin level is the largest c below which every sample was caught.
//! The catch is the configured one (`controller.catch_law`): κ_u, or the NMPC law entered at
//! the sampled state as the supervisor enters it.

use super::file::{BasinEstimate, BasinLevel, DesignError};
use super::{state_on_level, DesignOptions};
use crate::config::ControllerConfig;
use crate::laws::lqr::Lqr;
use crate::laws::mpc::{CatchLaw, MpcLaw};
use crate::model::energy::w;
use crate::model::{Equilibrium, Params};
use crate::plant::{RigConfig, SimulatedPlant};
use crate::rng::Rng;

pub fn estimate(
    params: &Params,
    lqr: &Lqr,
    rig: &RigConfig,
    ts: f64,
    c: &ControllerConfig,
    opts: &DesignOptions,
) -> Result<BasinEstimate, DesignError> {
    let grid = [
        0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3, 0.4, 0.55,
    ];
    let mut rng = Rng::new(opts.seed);
    let mut levels = Vec::new();
    let mut c_basin = 0.0;
    let mut all_ok = true;
    let mut c_even_odds = 0.0;
    let mut even_ok = true;
    let steps = (3.0 / ts) as usize;
    for &level in &grid {
        let mut caught = 0;
        for _ in 0..opts.basin_samples {
            let x0 = state_on_level(params, Equilibrium::Upright, level, &mut rng);
            let mut plant = SimulatedPlant::new(*params, *rig, ts, x0, vec![], rng.next_u64());
            let mut obs = c.observer.build(params, ts);
            // The observer starts at the true state: a catch follows a throw during which the
            // estimate has converged.
            obs.initialize(&x0, ts);
            let mut mpc = match c.catch_law {
                CatchLaw::KappaU => None,
                CatchLaw::Nmpc => {
                    let cfg = super::file::nmpc_config(c, rig.torque_limit);
                    Some(MpcLaw::upright(params, cfg, ts))
                }
            };
            let mut u_prev = 0.0;
            let mut ok = true;
            for k in 0..steps {
                let y = plant.measure();
                let x_hat = obs.update(y, u_prev);
                let raw = match mpc.as_mut() {
                    Some(m) => {
                        if k == 0 {
                            m.enter(&x_hat, rig.torque_limit);
                        }
                        m.torque(&x_hat)
                    }
                    None => lqr.torque(&x_hat),
                };
                let u = plant.saturate(raw);
                u_prev = plant.advance(u);
                if w(params, Equilibrium::Upright, &plant.state()) > 5.0 {
                    ok = false;
                    break;
                }
            }
            if ok && w(params, Equilibrium::Upright, &plant.state()) < 0.005 {
                caught += 1;
            }
        }
        let frac = caught as f64 / opts.basin_samples as f64;
        levels.push(BasinLevel {
            w_u: level,
            caught_fraction: frac,
        });
        if even_ok && 2 * caught >= opts.basin_samples {
            c_even_odds = level;
        } else {
            even_ok = false;
        }
        if all_ok && caught == opts.basin_samples {
            c_basin = level;
        } else {
            all_ok = false;
        }
    }
    if c_basin == 0.0 {
        return Err(DesignError::NoBasin(format!(
            "not all samples at W_u = {} were caught: the catch law cannot hold this plant within its torque limit",
            grid[0]
        )));
    }
    Ok(BasinEstimate {
        samples_per_level: opts.basin_samples,
        levels,
        c_basin,
        c_even_odds,
    })
}
