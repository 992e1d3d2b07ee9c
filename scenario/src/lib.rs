//! # scenario — the paper's figures and experiments as runnable scenario files
//!
//! [`spec`] defines the TOML format, [`catalog`] the built-in scenarios (the files of
//! `scenarios/`, compiled in), [`run`] runs one headless in simulated time and returns
//! [`run::Metrics`] and time series, and [`plot`] draws PNG figures like the paper's.

pub mod catalog;
pub mod findings;
pub mod plot;
pub mod record;
pub mod run;
pub mod spec;

pub use perception::path;
pub use run::{Metrics, Observer, RunResult, build, run, run_observed};
pub use spec::{Scenario, ScenarioError};
