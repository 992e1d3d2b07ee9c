//! The broad phase of large obstacle sets (the bounding-volume hierarchy from
//! `INDEXED_FROM` obstacles on) finds exactly the pairs that querying each obstacle alone finds, before and after
//! obstacles move, refitted or not; and each (link, obstacle) pair appears once, at the
//! nearest of the link's capsules.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use nalgebra::Vector3;
use sim::distance::{ArmGeometry, Obstacle, ObstacleSet, Other, Proximity, Shape, arm_obstacle_proximities};
use sim::{ArmData, Pose};

struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

fn lwr() -> ArmGeometry {
    let arm = sim::robots::lwr("lwr", Pose::translation(0.0, 0.0, 0.0));
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &[0.3, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]);
    let mut g = ArmGeometry::new(&arm);
    g.update(&d);
    g
}

fn obstacles(n: usize, rng: &mut Lcg) -> Vec<Obstacle> {
    (0..n)
        .map(|k| {
            let shape = match k % 3 {
                0 => Shape::Sphere { radius_m: rng.range(0.01, 0.06) },
                1 => Shape::Capsule { half_length_m: rng.range(0.0, 0.1), radius_m: rng.range(0.01, 0.05) },
                _ => Shape::Box { half_extents_m: Vector3::new(rng.range(0.01, 0.05), 0.03, rng.range(0.01, 0.08)) },
            };
            let pose = Pose::translation(rng.range(-0.9, 0.9), rng.range(-0.9, 0.9), rng.range(-0.2, 1.4));
            Obstacle { id: k as u32, shape, pose }
        })
        .collect()
}

/// (link, obstacle id, distance) of every pair, sorted.
fn pairs(set: &ObstacleSet, out: &[Proximity]) -> Vec<(usize, u32, f64)> {
    let mut v: Vec<(usize, u32, f64)> = out
        .iter()
        .map(|p| match p.other {
            Other::Obstacle(k) => (p.link, set.id(k), p.distance_m),
            Other::Link(_) => unreachable!("obstacle queries give obstacles"),
        })
        .collect();
    v.sort_by_key(|a| (a.0, a.1));
    v
}

/// The pairs found by querying every obstacle in a set of its own (no hierarchy).
fn one_by_one(geom: &ArmGeometry, list: &[Obstacle], cutoff: f64) -> Vec<(usize, u32, f64)> {
    let mut all = Vec::new();
    for o in list {
        let set = ObstacleSet::new(std::slice::from_ref(o)).unwrap();
        let mut out = Vec::new();
        arm_obstacle_proximities(geom, &set, cutoff, &mut out);
        all.extend(pairs(&set, &out));
    }
    all.sort_by_key(|a| (a.0, a.1));
    all
}

#[test]
fn the_hierarchy_finds_the_same_pairs_as_one_obstacle_at_a_time() {
    let geom = lwr();
    let mut rng = Lcg(5);
    let from = sim::distance::INDEXED_FROM;
    for n in [from - 1, from, 1000] {
        let mut list = obstacles(n, &mut rng);
        let mut set = ObstacleSet::new(&list).unwrap();
        for cutoff in [0.0, 0.1, 0.3] {
            let mut out = Vec::new();
            arm_obstacle_proximities(&geom, &set, cutoff, &mut out);
            let want = one_by_one(&geom, &list, cutoff);
            assert_eq!(pairs(&set, &out), want, "{n} obstacles, cut-off {cutoff}");
            assert!(cutoff < 0.3 || want.len() > 20, "{n}: {} pairs only: the test needs some", want.len());
        }
        // Move every obstacle: stale (no refit) and refitted give the same pairs.
        for (i, o) in list.iter_mut().enumerate() {
            o.pose = Pose::translation(rng.range(-0.9, 0.9), rng.range(-0.9, 0.9), rng.range(-0.2, 1.4));
            set.set_pose(i, &o.pose).unwrap();
        }
        let want = one_by_one(&geom, &list, 0.3);
        let mut out = Vec::new();
        arm_obstacle_proximities(&geom, &set, 0.3, &mut out);
        assert_eq!(pairs(&set, &out), want, "{n} obstacles moved, not refitted");
        set.refit();
        out.clear();
        arm_obstacle_proximities(&geom, &set, 0.3, &mut out);
        assert_eq!(pairs(&set, &out), want, "{n} obstacles moved and refitted");
    }
}

#[test]
fn each_link_and_obstacle_pair_appears_once() {
    let geom = lwr();
    let mut rng = Lcg(9);
    let list = obstacles(300, &mut rng);
    let set = ObstacleSet::new(&list).unwrap();
    let mut out = Vec::new();
    arm_obstacle_proximities(&geom, &set, 0.4, &mut out);
    let p = pairs(&set, &out);
    let mut keys: Vec<(usize, u32)> = p.iter().map(|x| (x.0, x.1)).collect();
    keys.dedup();
    assert_eq!(keys.len(), p.len(), "a (link, obstacle) pair twice");
    assert!(p.len() > 30, "{} pairs", p.len());
}

#[test]
fn a_visitor_lowering_the_cut_off_gets_the_k_nearest_pairs() {
    // The controller's search for its nearest critical points: once it holds k pairs it
    // lowers the cut-off to the farthest of them. The k it ends with are the k nearest of
    // the full query, with and without the hierarchy.
    let geom = lwr();
    let mut rng = Lcg(13);
    for n in [100, 1000] {
        let list = obstacles(n, &mut rng);
        let set = ObstacleSet::new(&list).unwrap();
        let mut full = Vec::new();
        arm_obstacle_proximities(&geom, &set, 0.4, &mut full);
        let mut want = pairs(&set, &full);
        want.sort_by(|a, b| a.2.total_cmp(&b.2));
        for k in [1, 10, 40] {
            assert!(want.len() > 2 * k, "{n}: {} pairs only", want.len());
            let mut kept: Vec<Proximity> = Vec::new();
            let mut visited = 0;
            sim::distance::each_arm_obstacle_proximity(&geom, &set, 0.4, |p| {
                visited += 1;
                if kept.len() < k {
                    kept.push(p);
                } else {
                    let far = (0..k).max_by(|&i, &j| kept[i].distance_m.total_cmp(&kept[j].distance_m)).unwrap();
                    assert!(
                        p.distance_m < kept[far].distance_m,
                        "a pair beyond the lowered cut-off came: {} vs {} ({n}, k {k}, link {})",
                        p.distance_m,
                        kept[far].distance_m,
                        p.link
                    );
                    kept[far] = p;
                }
                if kept.len() < k { 0.4 } else { kept.iter().map(|q| q.distance_m).fold(f64::NEG_INFINITY, f64::max) }
            });
            let mut got = pairs(&set, &kept);
            got.sort_by(|a, b| a.2.total_cmp(&b.2));
            assert_eq!(got.iter().map(|g| g.2).collect::<Vec<_>>(), want[..k].iter().map(|w| w.2).collect::<Vec<_>>());
            assert!(
                visited < want.len(),
                "{n} obstacles, k {k}: {visited} visits of {} pairs: nothing pruned",
                want.len()
            );
        }
    }
}
