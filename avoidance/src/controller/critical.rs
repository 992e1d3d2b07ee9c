//! Critical points: the points of the arm nearest to each obstacle and to each link of the
//! other arms within `d_i` (Fig. 1), their distance vectors `n_o`, the `d_b` abort, and the
//! reduced Jacobians `J_do = n_oᵀ J_o` of eq. (15).

use nalgebra::Vector3;
use sim::distance::{Other, Proximity, arm_arm_proximities, each_arm_obstacle_proximity};

use super::Controller;
use crate::io::{Avoided, CriticalPoint, StepInput, StepOutput};

/// Most critical points one step considers.
pub const MAX_CRITICAL: usize = 64;

impl Controller {
    /// Distances to obstacles and other arms within `d_i`, one critical point per (link,
    /// obstacle) and (link, other-arm link) pair.
    pub(super) fn collect_critical(&mut self, input: &StepInput, out: &mut StepOutput, sensing: bool) {
        let crit = &mut out.status.critical;
        crit.clear();
        let cutoff = self.params.d_i_m;
        // One critical point per (link, body) pair: the paper's critical points are every
        // point of the arm near an obstacle (Fig. 1). Keeping adjacent links apart (rather
        // than only the nearest link per obstacle) avoids switching between them. The
        // distance queries give each pair once; past MAX_CRITICAL the nearest are kept (the
        // farthest kept is replaced by a nearer one, found again only after a replacement),
        // so the cost stays linear in the pairs within d_i.
        let mut farthest: Option<usize> = None;
        let mut keep = |p: &Proximity, avoided: Avoided, crit: &mut Vec<CriticalPoint>| {
            if crit.len() < MAX_CRITICAL {
                crit.push(critical_from(p, avoided));
                return;
            }
            let f = *farthest.get_or_insert_with(|| farthest_of(crit));
            if p.distance_m < crit[f].distance_m {
                crit[f] = critical_from(p, avoided);
                farthest = None;
            }
        };
        // The obstacles' pairs go straight to `keep` (no buffer: no allocation however many).
        each_arm_obstacle_proximity(&self.geometry, input.obstacles, cutoff, |p| {
            if let Other::Obstacle(k) = p.other {
                keep(&p, Avoided::Obstacle(k), crit);
            }
        });
        for (a, other) in input.other_arms.iter().enumerate() {
            self.prox.clear();
            arm_arm_proximities(&self.geometry, other, cutoff, &mut self.prox);
            for p in &self.prox {
                if let Other::Link(l) = p.other {
                    keep(p, Avoided::ArmLink(a, l), crit);
                }
            }
        }
        let min = crit.iter().map(|c| c.distance_m).fold(f64::INFINITY, f64::min);
        out.status.min_distance_m = min;
        if sensing && min < self.params.d_b_m {
            self.aborted = true;
        }
    }

    /// Reduced Jacobians `J_do,k` (15) of every critical point into the rows of `jdo`.
    pub(super) fn reduced_jacobians(&mut self, out: &StepOutput) {
        let n = self.model.dof();
        for (k, c) in out.status.critical.iter().enumerate() {
            self.model.point_jacobian(&self.data, c.link, &c.point_robot, &mut self.jo6);
            for col in 0..n {
                self.jdo[(k, col)] =
                    c.normal.x * self.jo6[(0, col)] + c.normal.y * self.jo6[(1, col)] + c.normal.z * self.jo6[(2, col)];
            }
        }
    }
}

/// Index of the farthest of `crit` (not empty).
fn farthest_of(crit: &[CriticalPoint]) -> usize {
    let mut f = 0;
    for (i, c) in crit.iter().enumerate() {
        if c.distance_m > crit[f].distance_m {
            f = i;
        }
    }
    f
}

fn critical_from(p: &Proximity, avoided: Avoided) -> CriticalPoint {
    CriticalPoint {
        link: p.link,
        avoided,
        distance_m: p.distance_m,
        point_robot: p.point_robot,
        point_other: p.point_other,
        normal: p.normal,
        activation: 0.0,
        alpha_h: 0.0,
        weight: 0.0,
        virtual_force_n: Vector3::zeros(),
    }
}
