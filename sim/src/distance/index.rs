//! A bounding-volume hierarchy over the obstacles' boxes (parry's `Bvh`), for sets of
//! [`INDEXED_FROM`] obstacles or more: the broad phase then visits the obstacles whose boxes
//! overlap a link's, in time logarithmic in the set instead of one box test per obstacle.
//!
//! Moving an obstacle updates its leaf at once and marks the tree stale; [`Index::refit`]
//! (called by [`ObstacleSet::refit`](super::ObstacleSet::refit) after the poses of a step)
//! repairs the inner boxes without allocating. While stale, queries fall back to the linear
//! scan, so a forgotten refit costs time, never a wrong distance.

use nalgebra::Vector3;
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace};

/// Obstacles from which a set keeps a hierarchy. Below, testing every box is faster
/// (`cargo bench -p avoidance --bench scaling`: with 100 obstacles the distance query took
/// 1.9 µs scanning, 3.5 µs through the hierarchy; with 1000, 31 µs and 27 µs).
pub const INDEXED_FROM: usize = 256;

fn aabb(lo: &Vector3<f64>, hi: &Vector3<f64>) -> Aabb {
    Aabb::new(PVec::new(lo.x, lo.y, lo.z), PVec::new(hi.x, hi.y, hi.z))
}

/// The hierarchy and its refit workspace.
#[derive(Clone, Default)]
pub(super) struct Index {
    bvh: Bvh,
    workspace: BvhWorkspace,
    stale: bool,
}

impl std::fmt::Debug for Index {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Index").field("leaves", &self.bvh.leaf_count()).field("stale", &self.stale).finish()
    }
}

impl Index {
    /// A hierarchy over `boxes` (leaf `i` is obstacle `i`).
    pub(super) fn new<'a>(boxes: impl Iterator<Item = (&'a Vector3<f64>, &'a Vector3<f64>)>) -> Self {
        let leaves: Vec<Aabb> = boxes.map(|(lo, hi)| aabb(lo, hi)).collect();
        let mut index = Self {
            bvh: Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves),
            workspace: BvhWorkspace::default(),
            stale: false,
        };
        // The first refit sizes the workspace, so later ones do not allocate.
        index.bvh.refit(&mut index.workspace);
        index
    }

    /// Obstacle `i` moved to the box `lo`–`hi`.
    pub(super) fn update(&mut self, i: usize, lo: &Vector3<f64>, hi: &Vector3<f64>) {
        self.bvh.insert_or_update_partially(aabb(lo, hi), i as u32, 0.0);
        self.stale = true;
    }

    /// Repair the inner boxes after moves.
    pub(super) fn refit(&mut self) {
        if self.stale {
            self.bvh.refit(&mut self.workspace);
            self.stale = false;
        }
    }

    /// Call `f` with every obstacle whose box overlaps `lo`–`hi`; `false` (and no call)
    /// when the tree is stale.
    pub(super) fn overlapping(&self, lo: &Vector3<f64>, hi: &Vector3<f64>, mut f: impl FnMut(usize)) -> bool {
        if self.stale {
            return false;
        }
        let q = aabb(lo, hi);
        for leaf in self.bvh.intersect_aabb(&q) {
            f(leaf as usize);
        }
        true
    }
}
