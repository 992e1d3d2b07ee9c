//! The built-in scenarios: the TOML files of `scenarios/`, compiled into the binary so
//! `veer scenario run <name>` works from any directory.

use std::path::Path;

use crate::spec::{Scenario, ScenarioError};

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        /// (name, TOML text) of every built-in scenario.
        pub const BUILTIN: &[(&str, &str)] = &[$(($name, include_str!(concat!("../../scenarios/", $name, ".toml")))),*];
    };
}

builtin![
    "fig4a-ex",
    "fig4b-ap",
    "fig5-pt",
    "fig6-cf-compliant",
    "fig7-cf-stiff",
    "fig10-tf",
    "fig12-vf",
    "fig15-velocity",
    "fig15-camera",
    "fig17-cf-stiff",
    "fig17-cf-medium",
    "fig17-cf-compliant",
    "fig18-tf-bumpers",
    "fig19-vf-0",
    "fig19-vf-1",
    "fig19-vf-2",
    "fig19-vf-3",
    "fig19-vf-3-camera",
    "dual-lwr-self-collision",
    "demo-dual-lwr",
    "dual-lwr-imitation",
    "lwr-person",
    "dual-lwr-depth",
    "fig4-qp",
];

/// A built-in scenario by name, or a scenario file by path.
pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    if let Some((name, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        return Scenario::from_toml(text, &format!("built-in scenario {name}"));
    }
    let path = Path::new(name_or_path);
    if path.extension().is_some_and(|e| e == "toml") || path.exists() {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
        return Scenario::from_toml_in(&text, &path.display().to_string(), path.parent());
    }
    Err(ScenarioError::Unknown(name_or_path.into()))
}
