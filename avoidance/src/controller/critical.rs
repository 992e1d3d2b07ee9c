//! Critical points: the points of the arm nearest to each obstacle and to each link of the
//! other arms within `d_i` (Fig. 1), their distance vectors `n_o`, the `d_b` abort (with its
//! stopping horizon: [`crate::ControllerParams::abort_horizon_s`]), and the reduced
//! Jacobians `J_do = n_oᵀ J_o` of eq. (15).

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
        // farthest kept, on top of a heap, is replaced by a nearer one), so the cost stays
        // linear in the pairs within d_i. `keep` answers the distance a pair must beat to be
        // kept from then on: the obstacle query prunes with it (a pair it skips could not
        // have replaced one kept), a search for the MAX_CRITICAL nearest.
        let mut heap = FarthestFirst::new();
        let mut keep = |p: &Proximity, avoided: Avoided, crit: &mut Vec<CriticalPoint>| -> f64 {
            if crit.len() < MAX_CRITICAL {
                crit.push(critical_from(p, avoided));
                if crit.len() < MAX_CRITICAL {
                    return cutoff;
                }
                heap.build(crit);
            } else if p.distance_m < crit[heap.top()].distance_m {
                crit[heap.top()] = critical_from(p, avoided);
                heap.sift_down(crit, 0);
            }
            crit[heap.top()].distance_m
        };
        // The obstacles' pairs go straight to `keep` (no buffer: no allocation however many).
        each_arm_obstacle_proximity(&self.geometry, input.obstacles, cutoff, |p| match p.other {
            Other::Obstacle(k) => keep(&p, Avoided::Obstacle(k), crit),
            Other::Link(_) => cutoff,
        });
        for (a, other) in input.other_arms.iter().enumerate() {
            self.prox.clear();
            arm_arm_proximities(&self.geometry, other, cutoff, &mut self.prox);
            for p in &self.prox {
                if let Other::Link(l) = p.other {
                    let _ = keep(p, Avoided::ArmLink(a, l), crit);
                }
            }
        }
        for c in crit.iter_mut() {
            if let Avoided::Obstacle(k) = c.avoided {
                c.other_velocity_m_s = input.obstacles.velocity(k);
            }
        }
        let min = crit.iter().map(|c| c.distance_m).fold(f64::INFINITY, f64::min);
        out.status.min_distance_m = min;
        // The abort: a point inside d_b, or one that would reach it within the stopping
        // horizon at its present rate of approach, relative to the obstacle's velocity (the
        // link's from the last forward_velocity).
        let horizon_s = self.params.abort_horizon();
        let predicted = crit.iter().fold(min, |m, c| {
            let v = self.data.velocity[c.link].point_velocity(&c.point_robot) - c.other_velocity_m_s;
            m.min(c.distance_m + c.normal.dot(&v).min(0.0) * horizon_s)
        });
        if sensing && predicted < self.params.d_b_m {
            self.aborted = true;
        }
    }

    /// Reduced Jacobians `J_do,k` (15) of every critical point into the rows of `jdo`.
    pub(super) fn reduced_jacobians(&mut self, out: &StepOutput) {
        let n = self.model.dof();
        for (k, c) in out.status.critical.iter().enumerate() {
            for col in c.link + 1..n {
                self.jdo[(k, col)] = 0.0;
            }
            let jdo = &mut self.jdo;
            self.model.point_jacobian_along(&self.data, c.link, &c.point_robot, &c.normal, |col, x| jdo[(k, col)] = x);
        }
    }
}

/// The indices of a full set of critical points, a binary max-heap on their distance: the
/// farthest on top, replaced and sifted down in log₂ [`MAX_CRITICAL`] steps.
struct FarthestFirst {
    idx: [usize; MAX_CRITICAL],
}

impl FarthestFirst {
    fn new() -> Self {
        Self { idx: std::array::from_fn(|i| i) }
    }

    /// Index (into the critical points) of the farthest.
    fn top(&self) -> usize {
        self.idx[0]
    }

    /// Order the heap over `crit` (MAX_CRITICAL of them).
    fn build(&mut self, crit: &[CriticalPoint]) {
        for i in (0..MAX_CRITICAL / 2).rev() {
            self.sift_down(crit, i);
        }
    }

    /// Restore the order below heap position `i` after its point changed.
    fn sift_down(&mut self, crit: &[CriticalPoint], mut i: usize) {
        let d = |h: &Self, k: usize| crit[h.idx[k]].distance_m;
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            let mut big = i;
            if l < MAX_CRITICAL && d(self, l) > d(self, big) {
                big = l;
            }
            if r < MAX_CRITICAL && d(self, r) > d(self, big) {
                big = r;
            }
            if big == i {
                return;
            }
            self.idx.swap(i, big);
            i = big;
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
        other_velocity_m_s: Vector3::zeros(),
        activation: 0.0,
        alpha_h: 0.0,
        weight: 0.0,
        virtual_force_n: Vector3::zeros(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(d: f64) -> CriticalPoint {
        let p = Proximity {
            link: 0,
            other: Other::Obstacle(0),
            distance_m: d,
            point_robot: Vector3::zeros(),
            point_other: Vector3::zeros(),
            normal: Vector3::x(),
        };
        critical_from(&p, Avoided::Obstacle(0))
    }

    #[test]
    fn the_heap_keeps_the_nearest_and_tops_the_farthest_of_them() {
        // 500 distances in a scrambled order (a multiplicative walk modulo a prime).
        let all: Vec<f64> = (1..=500u64).map(|k| ((k * 7919) % 503) as f64 * 1e-3).collect();
        let mut crit: Vec<CriticalPoint> = Vec::new();
        let mut heap = FarthestFirst::new();
        for &d in &all {
            if crit.len() < MAX_CRITICAL {
                crit.push(point(d));
                if crit.len() == MAX_CRITICAL {
                    heap.build(&crit);
                }
            } else if d < crit[heap.top()].distance_m {
                crit[heap.top()] = point(d);
                heap.sift_down(&crit, 0);
            }
            if crit.len() == MAX_CRITICAL {
                let max = crit.iter().map(|c| c.distance_m).fold(f64::NEG_INFINITY, f64::max);
                assert_eq!(crit[heap.top()].distance_m, max);
            }
        }
        let mut kept: Vec<f64> = crit.iter().map(|c| c.distance_m).collect();
        kept.sort_by(f64::total_cmp);
        let mut sorted = all.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(kept, sorted[..MAX_CRITICAL]);
    }
}
