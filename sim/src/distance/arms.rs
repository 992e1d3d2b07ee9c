//! Distances between the links of two arms (the dual cell's self-collision avoidance):
//! capsule pairs, pruned by their boxes.

use super::{ArmGeometry, Other, Proximity, aabb_overlap, capsule_capsule, keep_nearest};

/// Append to `out` one [`Proximity`] per (link of `arm`, link of `other`) pair closer than
/// `cutoff_m`, seen from `arm` (`Other::Link` indexes `other`'s links).
pub fn arm_arm_proximities(arm: &ArmGeometry, other: &ArmGeometry, cutoff_m: f64, out: &mut Vec<Proximity>) {
    // Capsules are stored link by link, so one link's results are contiguous in `out`.
    let mut start = out.len();
    let mut current = usize::MAX;
    for &(link, a, b, r) in &arm.capsules {
        if link != current {
            current = link;
            start = out.len();
        }
        let m = r + cutoff_m;
        let lo = a.inf(&b).add_scalar(-m);
        let hi = a.sup(&b).add_scalar(m);
        for &(olink, oa, ob, or) in &other.capsules {
            let olo = oa.inf(&ob).add_scalar(-or);
            let ohi = oa.sup(&ob).add_scalar(or);
            if !aabb_overlap(&lo, &hi, &olo, &ohi) {
                continue;
            }
            let (d, pr, po, n) = capsule_capsule(&a, &b, r, &oa, &ob, or);
            if d < cutoff_m {
                keep_nearest(
                    out,
                    start,
                    Proximity {
                        link,
                        other: Other::Link(olink),
                        distance_m: d,
                        point_robot: pr,
                        point_other: po,
                        normal: n,
                    },
                );
            }
        }
    }
}
