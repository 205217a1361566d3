//! `pendubot sim SCENARIO.yaml` and `pendubot sim --monte-carlo N`.

use crate::sim_output::{finish, SimArgs};
use anyhow::Result;
use pendubot_core::sim::{run as run_sim, Sample, StopRule};
use pendubot_nodes::files::LoadedScenario;

pub fn run(a: SimArgs) -> Result<bool> {
    let path = a.scenario.clone().unwrap_or_else(crate::default_scenario);
    let loaded = LoadedScenario::load(&path)?;
    let sc = &loaded.scenario;
    let design = loaded.design(a.design.as_deref(), a.json)?;
    if a.monte_carlo.is_some() || a.replay.is_some() {
        return crate::monte_carlo::run(&a, &loaded, &design);
    }
    let mut samples: Vec<Sample> = Vec::new();
    let keep = !a.no_output;
    let summary = run_sim(sc, design.assemble(sc)?, StopRule::FullDuration, |s| {
        if keep {
            samples.push(*s)
        }
    });
    let th = sc
        .controller
        .supervisor
        .unwrap_or(design.supervisor)
        .thresholds;
    finish(&a, &sc.name, &summary, &samples, keep, Some(&th))
}
