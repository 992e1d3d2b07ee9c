//! # perception — where obstacles and task targets come from
//!
//! Sources turn time into `protocol` messages: [`ScenarioSource`] replays a scenario's
//! obstacles and task paths. [`run`] is the bus node (`veer perceive`); [`PerceiveParams`]
//! its tunables. A new source is a module beside [`scenario_source`], published by [`run`].

pub mod params;
pub mod run;
pub mod scenario_source;

pub use params::PerceiveParams;
pub use run::{PerceiveArgs, run};
pub use scenario_source::{NS_PER_S, ScenarioSource, ns, quaternion_xyzw};
