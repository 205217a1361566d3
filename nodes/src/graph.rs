//! What every node of a launch loads: the launch config, its scenario, the design, the network
//! settings, and the sample clock (sample k ↔ stamp k·Ts, exact in nanoseconds).

use crate::config::{ClockMode, LoadedLaunch};
use crate::dds::Network;
use crate::files::{load_design, obtain_design, LoadedScenario};
use anyhow::{anyhow, bail, Result};
use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::model::Params;
use pendubot_core::stages::ControlStack;
use pendubot_msgs::builtin_interfaces::Time;
use pendubot_msgs::std_msgs::Header;
use std::path::Path;

pub struct Setup {
    pub launch: LoadedLaunch,
    pub scenario: Scenario,
    pub design: Design,
    pub params: Params,
    pub network: Network,
    pub clock: SampleClock,
}

impl Setup {
    pub fn load(path: &Path) -> Result<Self> {
        let launch = LoadedLaunch::load(path)?;
        let sc_path = launch.scenario_path();
        let loaded = LoadedScenario::load(&sc_path)?;
        let mut scenario = loaded.scenario.clone();
        if let Some(d) = launch.config.duration {
            scenario.duration = d;
        }
        if let Some(ts) = launch.config.ts {
            scenario.ts = ts;
        }
        scenario.validate().map_err(|e| {
            anyhow!(
                "{} with the overrides of {}: {e}",
                sc_path.display(),
                path.display()
            )
        })?;
        let c = &launch.config;
        let needs_mpc = scenario.unified()
            || scenario.controller.catch_law == pendubot_core::laws::mpc::CatchLaw::Nmpc;
        if needs_mpc
            && !c
                .nodes
                .values()
                .any(|n| n.laws.contains(&pendubot_core::laws::Law::Mpc))
        {
            bail!(
                "{}: nodes: the scenario {} uses the NMPC (controller.catch_law: nmpc, or setpoints): a controller node must compute law nmpc (e.g. an mpc_controller node with laws: [nmpc])",
                path.display(),
                sc_path.display()
            );
        }
        if let (ClockMode::Realtime, Some(rate)) = (c.clock, c.rate_hz) {
            let ts_rate = 1.0 / scenario.ts;
            if (rate - ts_rate).abs() > 1e-6 * ts_rate {
                bail!(
                    "{}: rate_hz: {rate} Hz differs from 1/ts = {ts_rate} Hz of {}: the laws are designed for that sample time (use a scenario with ts = {})",
                    path.display(),
                    sc_path.display(),
                    1.0 / rate
                );
            }
        }
        if let Some(m) = c.plant.torque_limit_max {
            let l = scenario.plant.hardware.torque_limit;
            if m < l {
                bail!(
                    "{}: plant.torque_limit_max: {m} N·m: expected at least the scenario's plant.hardware.torque_limit ({l} N·m of {})",
                    path.display(),
                    sc_path.display()
                );
            }
        }
        let design_file = launch.design_path().or_else(|| loaded.design_path());
        let design = match design_file {
            // Unified mode runs the NMPC alone: the design's laws are not used, so any design
            // file will do (no plant check, as in the offline run: e.g. the 10 N·m design for a
            // 6 N·m run).
            Some(p) if scenario.unified() => load_design(&p)?,
            design_file => obtain_design(
                None,
                design_file,
                &scenario.plant,
                &scenario.controller,
                scenario.ts,
                true,
            )?,
        };
        let network = Network::resolve(c.domain_id, c.localhost_only)?;
        let clock = SampleClock::new(scenario.ts);
        let params = scenario.plant.params();
        Ok(Self {
            launch,
            scenario,
            design,
            params,
            network,
            clock,
        })
    }
    /// The controller stack of this launch's scenario from its design (each node takes its
    /// stage out of it).
    pub fn stack(&self) -> Result<ControlStack> {
        self.design
            .assemble(&self.scenario)
            .map_err(|e| anyhow!("design of {}: {e}", self.launch.scenario_path().display()))
    }
    pub fn namespace(&self) -> &str {
        &self.launch.config.namespace
    }
    pub fn lockstep(&self) -> bool {
        self.launch.config.clock == ClockMode::Lockstep
    }
    /// Samples of the run.
    pub fn samples(&self) -> u64 {
        (self.scenario.duration / self.scenario.ts).round() as u64
    }
}

/// Sample index ↔ simulation time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleClock {
    pub ts: f64,
    ts_nanos: i64,
}

impl SampleClock {
    pub fn new(ts: f64) -> Self {
        Self {
            ts,
            ts_nanos: (ts * 1e9).round() as i64,
        }
    }
    /// Time of sample k (what the offline simulator uses, so both agree exactly).
    pub fn t(&self, k: u64) -> f64 {
        k as f64 * self.ts
    }
    pub fn stamp(&self, k: u64) -> Time {
        Time::from_nanos(k as i64 * self.ts_nanos)
    }
    pub fn header(&self, k: u64) -> Header {
        Header {
            stamp: self.stamp(k),
            frame_id: String::new(),
        }
    }
    /// Sample of a stamp (nearest).
    pub fn sample_of(&self, t: Time) -> u64 {
        let n = t.to_nanos();
        ((n + self.ts_nanos / 2) / self.ts_nanos).max(0) as u64
    }
}
