//! Link–obstacle distances: one [`Proximity`] per (link, obstacle) pair within the cut-off,
//! the nearest over the link's capsules. Broad phase: the link's box grown by the cut-off
//! against the obstacles' boxes (scanned, or through the hierarchy of [`super::index`]),
//! then each obstacle's bounding sphere; narrow phase: segment–segment closest points for
//! spheres and capsules, parry's contact query for boxes and hulls. A visitor may lower the
//! cut-off as it goes (the search for the k nearest pairs: once it holds k, only nearer ones
//! matter), and every phase then prunes with the lowered one.

use nalgebra::Vector3;

use super::{ArmGeometry, CapsuleBound, Hit, ObstacleSet, Other, Prepared, PreparedObstacle, Proximity};
use super::{aabb_overlap, capsule_capsule, parry_contact};

/// Append to `out` one [`Proximity`] per (link, obstacle) pair closer than `cutoff_m`
/// (the nearest over the link's colliders). Does not allocate while `out` has capacity.
pub fn arm_obstacle_proximities(arm: &ArmGeometry, obstacles: &ObstacleSet, cutoff_m: f64, out: &mut Vec<Proximity>) {
    each_arm_obstacle_proximity(arm, obstacles, cutoff_m, |p| {
        out.push(p);
        cutoff_m
    });
}

/// [`arm_obstacle_proximities`], handing each pair to `f` instead of a vector: no buffer,
/// so no allocation however many pairs there are. `f` returns the cut-off for the pairs
/// still to come: `cutoff_m` to get every pair, less to get only pairs nearer than that (a
/// value above `cutoff_m` counts as `cutoff_m`). A pair is then handed over only if its
/// distance is below the cut-off in force when it is reached.
pub fn each_arm_obstacle_proximity(
    arm: &ArmGeometry,
    obstacles: &ObstacleSet,
    cutoff_m: f64,
    mut f: impl FnMut(Proximity) -> f64,
) {
    let mut cut_m = cutoff_m;
    // Capsules are stored link by link: one group per link.
    let caps = &arm.capsules;
    let mut first = 0;
    while first < caps.len() {
        let link = caps[first].0;
        let end = first + caps[first..].iter().take_while(|c| c.0 == link).count();
        let group = &caps[first..end];
        let bounds = &arm.bounds[first..end];
        let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
        // The boxes grow by the cut-off, never shrink: a lowered one may be negative (the
        // nearest pairs penetrate), and a box shrunk by it could miss a deeper penetration.
        for (&(_, _, _, r), bound) in group.iter().zip(bounds) {
            let m = r + cut_m.max(0.0);
            lo = lo.inf(&bound.lo.add_scalar(-m));
            hi = hi.sup(&bound.hi.add_scalar(m));
        }
        if group.len() == 1 && obstacles.index.is_none() {
            // One capsule and a short list: a tight loop of the box test, the bounding sphere
            // and the exact query (the visitor below costs 2–3× as much per pair here).
            let (_, a, b, r) = group[0];
            let bound = &bounds[0];
            for (k, o) in obstacles.items.iter().enumerate() {
                let prune_m = cut_m.max(0.0);
                let m = r + prune_m;
                if !aabb_overlap(&bound.lo.add_scalar(-m), &bound.hi.add_scalar(m), &o.aabb_min, &o.aabb_max)
                    || farther(bound, o, prune_m)
                {
                    continue;
                }
                if let Some(hit) = exact(&a, &b, r, o, cut_m) {
                    cut_m = f(proximity(link, k, hit)).min(cut_m);
                }
            }
            first = end;
            continue;
        }
        let mut visit = |k: usize| {
            let o = &obstacles.items[k];
            if let Some(p) = link_obstacle(link, group, bounds, k, o, cut_m) {
                cut_m = f(p).min(cut_m);
            }
        };
        let indexed = obstacles.index.as_ref().is_some_and(|ix| ix.overlapping(&lo, &hi, &mut visit));
        if !indexed {
            for (k, o) in obstacles.items.iter().enumerate() {
                if aabb_overlap(&lo, &hi, &o.aabb_min, &o.aabb_max) {
                    visit(k);
                }
            }
        }
        first = end;
    }
}

/// Whether obstacle `o` is at least `cut_m` away from the capsule of `bound` for sure: the
/// two bounding balls are (a lower bound of the distance, a squared comparison: no root, no
/// division).
#[inline]
fn farther(bound: &CapsuleBound, o: &PreparedObstacle, cut_m: f64) -> bool {
    let reach = cut_m + bound.r + o.bound_r;
    (o.bound_c - bound.c).norm_squared() >= reach * reach
}

/// The exact distance of the capsule `a`–`b` of radius `r` to obstacle `o`, if below
/// `cutoff_m`.
#[inline]
fn exact(a: &Vector3<f64>, b: &Vector3<f64>, r: f64, o: &PreparedObstacle, cutoff_m: f64) -> Option<Hit> {
    match &o.world {
        Prepared::Swept { a: oa, b: ob, r: or } => {
            let (d, pr, po, n) = capsule_capsule(a, b, r, oa, ob, *or);
            (d < cutoff_m).then_some((d, pr, po, n))
        }
        Prepared::Cuboid(c) => parry_contact(a, b, r, &o.pose, c, cutoff_m),
        Prepared::Hull(h) => parry_contact(a, b, r, &o.pose, h, cutoff_m),
    }
}

/// The nearest approach of obstacle `k` to the capsules of one link, if closer than
/// `cutoff_m`.
fn link_obstacle(
    link: usize,
    group: &[(usize, Vector3<f64>, Vector3<f64>, f64)],
    bounds: &[CapsuleBound],
    k: usize,
    o: &PreparedObstacle,
    cutoff_m: f64,
) -> Option<Proximity> {
    let mut best: Option<Hit> = None;
    // The broad tests prune with a cut-off of at least zero (see the link's box above).
    let prune_m = cutoff_m.max(0.0);
    for (&(_, a, b, r), bound) in group.iter().zip(bounds) {
        // The bounding balls' distance is a lower bound of the obstacle's: far ones end here
        // (tested first: cheaper than the box, and it rejects more of them).
        if farther(bound, o, prune_m) {
            continue;
        }
        if group.len() > 1 {
            let m = r + prune_m;
            if !aabb_overlap(&bound.lo.add_scalar(-m), &bound.hi.add_scalar(m), &o.aabb_min, &o.aabb_max) {
                continue;
            }
        }
        if let Some(h) = exact(&a, &b, r, o, cutoff_m)
            && best.is_none_or(|b| h.0 < b.0)
        {
            best = Some(h);
        }
    }
    best.map(|hit| proximity(link, k, hit))
}

/// The pair (`link`, obstacle `k`) at `hit`.
#[inline]
fn proximity(link: usize, k: usize, (d, pr, po, n): Hit) -> Proximity {
    Proximity { link, other: Other::Obstacle(k), distance_m: d, point_robot: pr, point_other: po, normal: n }
}
