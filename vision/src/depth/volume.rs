//! The volume a cluster stands for: its visible surface swept `hidden_depth_m` along the
//! viewing rays (what a depth camera cannot see behind a surface), as a box, a sphere or a
//! hull; and the merging of clusters whose swept volumes overlap (one object seen in pieces).

use nalgebra::Vector3;
use protocol::ShapeMsg;

use super::{ClusterShape, DepthParams, DepthPipeline, Voxel};
use crate::camera::Camera;

impl DepthPipeline {
    /// Merge clusters whose swept volumes' boxes overlap: an object an arm or another object
    /// hides in part is seen in pieces, each within the others' hidden depth. Merged
    /// members go to the first cluster; emptied clusters stay (and are dropped as small).
    pub(super) fn merge_overlapping(&mut self) {
        let p = &self.params;
        let eye = self.camera.pose.position_m;
        let boxes: Vec<(Vector3<f64>, Vector3<f64>)> = self
            .clusters
            .iter()
            .map(|members| {
                let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
                for &i in members {
                    let c = self.voxels.list[i].sum / self.voxels.list[i].n as f64;
                    let far = c + (c - eye).normalize() * p.hidden_depth_m;
                    lo = lo.inf(&c).inf(&far);
                    hi = hi.sup(&c).sup(&far);
                }
                (lo, hi)
            })
            .collect();
        let n = self.clusters.len();
        let mut root: Vec<usize> = (0..n).collect();
        fn find(root: &mut [usize], mut i: usize) -> usize {
            while root[i] != i {
                root[i] = root[root[i]];
                i = root[i];
            }
            i
        }
        for a in 0..n {
            for b in a + 1..n {
                let (la, ha) = &boxes[a];
                let (lb, hb) = &boxes[b];
                if (0..3).all(|k| la[k] <= hb[k] && lb[k] <= ha[k]) {
                    let (ra, rb) = (find(&mut root, a), find(&mut root, b));
                    if ra != rb {
                        root[ra.max(rb)] = ra.min(rb);
                    }
                }
            }
        }
        for c in 0..n {
            let r = find(&mut root, c);
            if r != c {
                let moved = std::mem::take(&mut self.clusters[c]);
                for &i in &moved {
                    self.cluster_of[i] = r as u32;
                }
                self.clusters[r].extend(moved);
            }
        }
    }
}

/// The shape of a cluster's swept volume, and its position.
pub(super) fn shape_of(
    p: &DepthParams,
    camera: &Camera,
    members: &[usize],
    voxels: &[Voxel],
) -> (ShapeMsg, Vector3<f64>) {
    let eye = camera.pose.position_m;
    let half_voxel = p.voxel_m / 2.0;
    let swept = members.iter().flat_map(|&i| {
        let c = voxels[i].sum / voxels[i].n as f64;
        let ray = (c - eye).normalize();
        [c, c + ray * p.hidden_depth_m]
    });
    match p.shape {
        ClusterShape::Box => {
            let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
            for q in swept {
                lo = lo.inf(&q);
                hi = hi.sup(&q);
            }
            let half = (hi - lo) / 2.0 + Vector3::repeat(half_voxel);
            (ShapeMsg::Box { half_extents_m: half.into() }, (lo + hi) / 2.0)
        }
        ClusterShape::Sphere => {
            let pts: Vec<Vector3<f64>> = swept.collect();
            let c = pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64;
            let r = pts.iter().map(|q| (q - c).norm()).fold(0.0, f64::max) + half_voxel;
            (ShapeMsg::Sphere { radius_m: r }, c)
        }
        ClusterShape::Hull => {
            let pts: Vec<Vector3<f64>> = swept.collect();
            let c = pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64;
            // Extreme points along 26 directions (cube faces, edges, corners), deduplicated.
            let mut idx: Vec<usize> = Vec::new();
            for dx in -1i32..=1 {
                for dy in -1i32..=1 {
                    for dz in -1i32..=1 {
                        if (dx, dy, dz) == (0, 0, 0) {
                            continue;
                        }
                        let d = Vector3::new(dx as f64, dy as f64, dz as f64);
                        if let Some((i, _)) = pts.iter().enumerate().max_by(|a, b| a.1.dot(&d).total_cmp(&b.1.dot(&d)))
                        {
                            idx.push(i);
                        }
                    }
                }
            }
            idx.sort_unstable();
            idx.dedup();
            let mut hull: Vec<[f64; 3]> = idx.iter().map(|&i| (pts[i] - c).into()).collect();
            if hull.len() < 4 {
                // Too few distinct extremes for a solid: a voxel-sized box around them.
                let h = half_voxel;
                hull = (0..8)
                    .map(|b| {
                        [
                            if b & 1 == 0 { -h } else { h },
                            if b & 2 == 0 { -h } else { h },
                            if b & 4 == 0 { -h } else { h },
                        ]
                    })
                    .collect();
            }
            (ShapeMsg::Hull { points_m: hull }, c)
        }
    }
}
