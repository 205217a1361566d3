//! Loading YAML files into the core's configuration types, with errors that name the file, the
//! key path and what was expected.

use anyhow::{anyhow, Context, Result};
use pendubot_core::config::{ControllerConfig, PlantConfig, Scenario};
use pendubot_core::design::Design;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Parses `text` (from `file`) as `T`, reporting the key path of the first error.
pub fn parse_yaml<T: DeserializeOwned>(text: &str, file: &Path) -> Result<T> {
    let de = serde_yaml::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        // serde_yaml prefixes its message with (part of) the path when it knows it; say it once.
        let inner = match inner.split_once(": ") {
            Some((head, rest)) if !head.contains(' ') && path.starts_with(head) => rest.to_string(),
            _ => inner,
        };
        let at = if path == "." {
            "(top level)".to_string()
        } else {
            path
        };
        anyhow!("{}: {at}: {inner}", file.display())
    })
}

/// Prefixes an error (a validation message that starts with its key path) with the file it is in.
pub fn in_file<E: std::fmt::Display>(file: &Path) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow!("{}: {e}", file.display())
}

pub fn read(file: &Path) -> Result<String> {
    std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))
}

/// A scenario file, validated, with the directory it lives in (relative paths resolve there).
pub struct LoadedScenario {
    pub scenario: Scenario,
    pub path: PathBuf,
}

impl LoadedScenario {
    pub fn load(file: &Path) -> Result<Self> {
        let scenario: Scenario = parse_yaml(&read(file)?, file)?;
        scenario.validate().map_err(in_file(file))?;
        Ok(Self {
            scenario,
            path: file.to_path_buf(),
        })
    }
    /// The design this scenario runs with: `explicit`, else the file the scenario names, else
    /// one computed on the spot (see [`obtain_design`]).
    pub fn design(&self, explicit: Option<&Path>, quiet: bool) -> Result<Design> {
        let sc = &self.scenario;
        if sc.unified() {
            // Unified mode runs the NMPC alone: the design's laws are not used, so any design
            // file will do (no plant check; e.g. the 10 N·m design for a 6 N·m run).
            if let Some(p) = explicit.map(Path::to_path_buf).or(self.design_path()) {
                return load_design(&p);
            }
        }
        obtain_design(
            explicit,
            self.design_path(),
            &sc.plant,
            &sc.controller,
            sc.ts,
            quiet,
        )
    }

    /// The design file the scenario names, resolved against the scenario's directory.
    pub fn design_path(&self) -> Option<PathBuf> {
        self.scenario
            .controller
            .design
            .as_ref()
            .map(|d| resolve(&self.path, d))
    }
}

pub fn resolve(relative_to: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        relative_to.parent().unwrap_or(Path::new(".")).join(p)
    }
}

/// What `pendubot design` reads: a plant, its controller settings and the sample time. A
/// scenario file is accepted too (its other keys are ignored by design).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFile {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "pendubot_core::config::default_ts")]
    pub ts: f64,
    #[serde(default)]
    pub plant: PlantConfig,
    #[serde(default)]
    pub controller: ControllerConfig,
}

pub fn load_plant_file(file: &Path) -> Result<PlantFile> {
    let text = read(file)?;
    // A scenario carries the same plant and controller sections.
    let value: serde_yaml::Value =
        serde_yaml::from_str(&text).with_context(|| format!("{}: not YAML", file.display()))?;
    let is_scenario = value.get("initial").is_some();
    let pf = if is_scenario {
        let s: Scenario = parse_yaml(&text, file)?;
        s.validate().map_err(in_file(file))?;
        PlantFile {
            name: s.name,
            description: s.description,
            ts: s.ts,
            plant: s.plant,
            controller: s.controller,
        }
    } else {
        let pf: PlantFile = parse_yaml(&text, file)?;
        pf.plant.validate("plant").map_err(in_file(file))?;
        pf.controller
            .validate("controller")
            .map_err(in_file(file))?;
        pf
    };
    Ok(pf)
}

pub fn load_design(file: &Path) -> Result<Design> {
    let d: Design = parse_yaml(&read(file)?, file)?;
    Ok(d)
}

/// The design a run uses: the file named explicitly or by the scenario, checked against the
/// plant; computed on the spot when there is none.
pub fn obtain_design(
    explicit: Option<&Path>,
    named: Option<PathBuf>,
    plant: &PlantConfig,
    c: &ControllerConfig,
    ts: f64,
    quiet: bool,
) -> Result<Design> {
    use pendubot_core::design::{design, DesignOptions};
    let path = explicit.map(Path::to_path_buf).or(named);
    match path {
        Some(p) => {
            let d = load_design(&p)?;
            d.fits(plant, c, ts)
                .map_err(|e| anyhow!("{}: {e}", p.display()))?;
            if let Some(caveat) = d.observer_caveat(c) {
                tracing::warn!("{}: {caveat}", p.display());
            }
            if let Some(caveat) = d.catch_law_caveat(c) {
                tracing::warn!("{}: {caveat}", p.display());
            }
            Ok(d)
        }
        None => {
            if !quiet {
                tracing::info!("no design file given: designing for this plant now (save one with `pendubot design -o`)");
            }
            let opts = DesignOptions {
                closed_loop_trials: 0,
                ..DesignOptions::default()
            };
            design(plant, c, ts, &opts, |_| {}).map_err(|e| anyhow!("design: {e}"))
        }
    }
}
