//! The words the messages share with the rest of veer: the avoidance [`Method`] (the one
//! list of methods) and what a critical point [`Avoided`].

use serde::{Deserialize, Serialize};

/// The avoidance method: the six of Žlajpah & Petrič and the QP baseline. The one list of methods: [`Method::ALL`];
/// `avoidance` implements each, scenario files and parameter queries name them in lower
/// case (`"ex"`), the wire carries the variant index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Exact solution in the reduced 1-D operational space, eqs. (15)–(22). Velocity level.
    #[default]
    Ex,
    /// Approximate solution, eqs. (23)–(25). Velocity level.
    Ap,
    /// Avoidance as a smoothly activated primary task, eqs. (28)–(35). Velocity level.
    Pt,
    /// Compliant null space, no sensors: contact forces act on the arm, eqs. (36)–(43).
    Cf,
    /// Tactile bumpers and virtual forces, eqs. (44)–(52).
    Tf,
    /// Proximity / vision virtual forces, eqs. (57)–(65).
    Vf,
    /// Not in the paper: the quadratic-programming baseline (velocity-damper inequalities,
    /// the task as the cost, joint limits as bounds; NEO, Drake). Velocity level.
    Qp,
}

impl Method {
    /// Every method, the paper's in its order, then the QP baseline: the one list tests,
    /// benches and the CLI use.
    pub const ALL: [Method; 7] = [Method::Ex, Method::Ap, Method::Pt, Method::Cf, Method::Tf, Method::Vf, Method::Qp];

    /// Whether the method commands torques (else joint velocities).
    pub fn is_torque_level(self) -> bool {
        matches!(self, Method::Cf | Method::Tf | Method::Vf)
    }

    /// Short upper-case name as in the paper.
    pub fn label(self) -> &'static str {
        match self {
            Method::Ex => "EX",
            Method::Ap => "AP",
            Method::Pt => "PT",
            Method::Cf => "CF",
            Method::Tf => "TF",
            Method::Vf => "VF",
            Method::Qp => "QP",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// What a critical point keeps its link away from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Avoided {
    /// An obstacle, by its id in the obstacle set.
    Obstacle {
        /// Obstacle id.
        id: u32,
    },
    /// A link of another arm of the cell (self-collision of the dual cell).
    ArmLink {
        /// Index of the other arm among the cell's other arms.
        arm: u16,
        /// Its link.
        link: u16,
    },
    /// A bumper of this link (TF): it is pressed.
    Bumper {
        /// Side: 0 left, 1 right.
        side: u8,
    },
}
