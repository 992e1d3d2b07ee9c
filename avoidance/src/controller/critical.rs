//! Critical points: the points of the arm nearest to each obstacle and to each link of the
//! other arms within `d_i` (Fig. 1), their distance vectors `n_o`, the `d_b` abort, and the
//! reduced Jacobians `J_do = n_oᵀ J_o` of eq. (15).

use nalgebra::Vector3;
use sim::distance::{Other, Proximity, arm_arm_proximities, arm_obstacle_proximities};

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
        self.prox.clear();
        arm_obstacle_proximities(&self.geometry, input.obstacles, cutoff, &mut self.prox);
        // One critical point per (link, body) pair: the paper's critical points are every
        // point of the arm near an obstacle (Fig. 1). Keeping adjacent links apart (rather
        // than only the nearest link per obstacle) avoids switching between them.
        let merge = |p: &Proximity, avoided: Avoided, crit: &mut Vec<CriticalPoint>| {
            if let Some(c) = crit.iter_mut().find(|c| c.avoided == avoided && c.link == p.link) {
                if p.distance_m < c.distance_m {
                    *c = critical_from(p, avoided);
                }
            } else if crit.len() < MAX_CRITICAL {
                crit.push(critical_from(p, avoided));
            } else if let Some(far) = crit.iter_mut().max_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
                && p.distance_m < far.distance_m
            {
                *far = critical_from(p, avoided);
            }
        };
        for p in &self.prox {
            if let Other::Obstacle(k) = p.other {
                merge(p, Avoided::Obstacle(k), crit);
            }
        }
        for (a, other) in input.other_arms.iter().enumerate() {
            self.prox.clear();
            arm_arm_proximities(&self.geometry, other, cutoff, &mut self.prox);
            for p in &self.prox {
                if let Other::Link(l) = p.other {
                    merge(p, Avoided::ArmLink(a, l), crit);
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
