//! The randomized benchmark suite (issue 14): families of cases nobody tuned, each
//! deterministic from its seed and a plain scenario file, run with every applicable method.
//!
//! * [`Family::Planar`]: the lab arm tracking a line, a circle or the path of section 6.1
//!   past 1–5 static or moving spheres and capsules;
//! * [`Family::Lwr`]: one LWR tracking a Cartesian line among spheres and boxes;
//! * [`Family::DualLwr`]: the two LWRs of section 6.2 on random joint-space motions that bring
//!   them together.
//!
//! A case is kept only if the arm **without avoidance** hits something while tracking,
//! checked by running it ([`no_avoidance`]: the thresholds shrunk to a tenth of a
//! millimetre), and starts clear of everything. The Cartesian families are labelled by the
//! end effector's desired path: [`Class::Feasible`] when every obstacle leaves it clear by
//! [`FEASIBLE_CLEARANCE_M`] (the task can be done without touching anything), else
//! [`Class::Conflicting`] when the path passes within [`CONFLICT_CLEARANCE_M`] (the task
//! cannot be done as given); a case in between is drawn again.
//!
//! [`generate`] makes the cases (it needs runs: the caller passes its runner), [`for_method`]
//! the scenario of a case and a method (that method's gains from the paper's figures:
//! [`profile`]), [`stats`] the outcomes and their tables.

mod draw;
pub mod stats;

use avoidance::{ControllerParams, Method};
use serde::{Deserialize, Serialize};

use crate::{RunError, RunResult, Scenario, catalog};

pub use draw::{Trace, generate};

/// Clearance (m) of every obstacle from the desired end-effector path that makes a case
/// feasible.
pub const FEASIBLE_CLEARANCE_M: f64 = 0.05;
/// Clearance (m) below which the path conflicts with an obstacle.
pub const CONFLICT_CLEARANCE_M: f64 = 0.01;
/// Clearance (m) every case starts with (so that no method starts inside its abort
/// distance).
pub const START_CLEARANCE_M: f64 = 0.05;
/// A run of a Cartesian task completes it when it did not abort and its last tracking error
/// is below this (m); a joint-space motion, when it did not abort
/// ([`stats::Outcome::completed`]).
pub const COMPLETED_ERROR: f64 = 0.01;

/// A family of cases.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// The lab arm, line / circle / section-6.1 path, 1–5 spheres and capsules.
    Planar,
    /// One LWR, a Cartesian line, spheres and boxes.
    Lwr,
    /// The dual LWR cell, joint-space motions that bring the arms together.
    DualLwr,
}

impl Family {
    /// Every family.
    pub const ALL: [Family; 3] = [Family::Planar, Family::Lwr, Family::DualLwr];

    /// Its name on the command line and in the tables.
    pub fn label(self) -> &'static str {
        match self {
            Family::Planar => "planar",
            Family::Lwr => "lwr",
            Family::DualLwr => "dual-lwr",
        }
    }

    /// The family named `s`.
    pub fn parse(s: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.label() == s)
    }

    /// The methods that apply: every method on the Cartesian families (the lab arm has the
    /// bumpers TF needs, the LWR none: TF would be CF there), the velocity-level methods on
    /// the joint-space tasks of the dual cell (the torque level needs a Cartesian task).
    pub fn methods(self) -> &'static [Method] {
        match self {
            Family::Planar => &[Method::Ex, Method::Ap, Method::Pt, Method::Cf, Method::Tf, Method::Vf, Method::Qp],
            Family::Lwr => &[Method::Ex, Method::Ap, Method::Pt, Method::Cf, Method::Vf, Method::Qp],
            Family::DualLwr => &[Method::Ex, Method::Ap, Method::Pt, Method::Qp],
        }
    }
}

/// What a case's desired path does with its obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Class {
    /// Every obstacle leaves the end-effector path clear by [`FEASIBLE_CLEARANCE_M`].
    Feasible,
    /// The end-effector path passes within [`CONFLICT_CLEARANCE_M`] of an obstacle.
    Conflicting,
    /// A joint-space task (the dual cell): no end-effector path to judge by.
    JointSpace,
}

impl Class {
    /// Its name in the tables.
    pub fn label(self) -> &'static str {
        match self {
            Class::Feasible => "feasible",
            Class::Conflicting => "conflicting",
            Class::JointSpace => "joint-space",
        }
    }
}

/// One case of a family: the scenario without a method (its obstacles, task and duration),
/// with how it was drawn.
#[derive(Debug, Clone)]
pub struct Case {
    /// Its family.
    pub family: Family,
    /// The seed it was drawn from.
    pub seed: u64,
    /// Its label.
    pub class: Class,
    /// The case (controller parameters: [`no_avoidance`]'s, replaced by [`for_method`]).
    pub scenario: Scenario,
    /// Candidates drawn before this one was kept (rejected: no hit without avoidance, not
    /// clear at the start, or between the two classes).
    pub rejected: u32,
    /// How deep the arm went into an obstacle (or the other arm) without avoidance (m, > 0).
    pub penetration_m: f64,
}

/// The gains of a method in a family, from the paper's figures: on the lab arm the
/// scenarios of Figs. 4 (EX, AP), 5 (PT), 6 (CF), 10 (TF) and 12 (VF), with their arm
/// scaling and contact model; on the LWRs the same controller gains, except PT's, which
/// are those of section 6.2 (`dual-lwr-self-collision`). The QP baseline takes EX's
/// (Fig. 4), with its method.
pub fn profile(family: Family, method: Method) -> Result<Scenario, crate::ScenarioError> {
    let name = match (family, method) {
        (Family::Lwr | Family::DualLwr, Method::Pt) => "dual-lwr-self-collision",
        // The QP baseline: EX's distances and rate (d_s = d_b, d_i as EX's).
        (_, Method::Ex | Method::Qp) => "fig4a-ex",
        (_, Method::Ap) => "fig4b-ap",
        (_, Method::Pt) => "fig5-pt",
        (_, Method::Cf) => "fig6-cf-compliant",
        (_, Method::Tf) => "fig10-tf",
        (_, Method::Vf) => "fig12-vf",
    };
    catalog::load(name)
}

/// `case` run with `method`: the method's gains ([`profile`]); on the lab arm also its arm
/// scaling, contact model and rate.
pub fn for_method(case: &Case, method: Method) -> Result<Scenario, crate::ScenarioError> {
    let p = profile(case.family, method)?;
    let mut s = case.scenario.clone();
    s.name = format!("{}-{}-{}", case.family.label(), case.seed, method.label().to_lowercase());
    s.description = format!(
        "suite case {} seed {} ({}), {} with the gains of `{}`",
        case.family.label(),
        case.seed,
        case.class.label(),
        method.label(),
        p.name
    );
    s.controller = ControllerParams { method, ..p.controller.clone() };
    if case.family == Family::Planar {
        s.contact = p.contact;
        s.control_rate_hz = p.control_rate_hz;
        s.substeps = p.substeps;
        for arm in &mut s.arms {
            arm.mass_scale = p.arms[0].mass_scale;
            arm.torque_limit_scale = p.arms[0].torque_limit_scale;
        }
    }
    s.validate()?;
    Ok(s)
}

/// Controller parameters that do not avoid: EX with `d_m` 0.1 mm, `d_i` 0.2 mm, no abort.
/// What "the arm without avoidance" runs with.
pub fn no_avoidance() -> ControllerParams {
    ControllerParams {
        method: Method::Ex,
        d_m_m: 1e-4,
        d_i_m: 2e-4,
        d_b_m: 0.0,
        abort_horizon_s: Some(0.0),
        ..ControllerParams::default()
    }
}

/// What the suite asks of the caller: run a scenario to its end, with arm 0's joint
/// positions at every control step.
pub type Runner<'a> = dyn FnMut(&Scenario) -> Result<(RunResult, Trace), RunError> + 'a;
