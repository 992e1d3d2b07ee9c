//! Distance vectors between links and obstacles: closed-form cases, penetration, the
//! broad phase, and arm against arm.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use nalgebra::Vector3;
use sim::distance::{
    ArmGeometry, Obstacle, ObstacleSet, Other, Shape, arm_arm_proximities, arm_obstacle_proximities, capsule_distance,
};
use sim::{ArmData, Pose};

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

#[test]
fn parallel_and_crossing_capsules() {
    // Two crossing segments 0.5 apart in z, radii 0.1 and 0.05.
    let p = capsule_distance(&v(-1.0, 0.0, 0.0), &v(1.0, 0.0, 0.0), 0.1, &v(0.0, -1.0, 0.5), &v(0.0, 1.0, 0.5), 0.05);
    assert!((p.distance_m - 0.35).abs() < 1e-15);
    assert!((p.normal - v(0.0, 0.0, -1.0)).norm() < 1e-15, "normal points from the other body to the robot");
    assert!((p.point_robot - v(0.0, 0.0, 0.1)).norm() < 1e-15);
    assert!((p.point_other - v(0.0, 0.0, 0.45)).norm() < 1e-15);
    assert!((p.d_o() - (p.point_robot - p.point_other)).norm() < 1e-15);
    // Penetrating: signed distance is minus the depth, normal still separates.
    let p = capsule_distance(&v(0.0, 0.0, 0.0), &v(1.0, 0.0, 0.0), 0.1, &v(0.5, 0.15, -1.0), &v(0.5, 0.15, 1.0), 0.1);
    assert!((p.distance_m + 0.05).abs() < 1e-15);
    assert!((p.normal - v(0.0, -1.0, 0.0)).norm() < 1e-15);
}

fn lab_arm_at(q: &[f64]) -> (sim::ArmModel, ArmGeometry) {
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, q);
    let mut g = ArmGeometry::new(&arm);
    g.update(&d);
    (arm, g)
}

#[test]
fn sphere_box_hull_against_straight_arm() {
    // Straight lab arm along x: link capsules of radius 0.015 on the x axis, 0 … 0.771 m.
    let (_, geom) = lab_arm_at(&[0.0; 4]);
    let square = |c: Vector3<f64>| -> Vec<Vector3<f64>> {
        let mut pts = vec![];
        for dx in [-0.05, 0.05] {
            for dy in [-0.05, 0.05] {
                for dz in [-0.05, 0.05] {
                    pts.push(c + v(dx, dy, dz));
                }
            }
        }
        pts
    };
    let obstacles = vec![
        Obstacle { id: 7, shape: Shape::Sphere { radius_m: 0.05 }, pose: Pose::translation(0.1, 0.2, 0.0) },
        Obstacle {
            id: 8,
            shape: Shape::Box { half_extents_m: v(0.05, 0.05, 0.05) },
            pose: Pose::translation(0.3, -0.25, 0.0),
        },
        Obstacle {
            id: 9,
            shape: Shape::ConvexHull { points_m: square(Vector3::zeros()) },
            pose: Pose::translation(0.5, 0.3, 0.0),
        },
        Obstacle {
            id: 10,
            shape: Shape::Capsule { half_length_m: 0.1, radius_m: 0.02 },
            pose: Pose::translation(0.7, -0.1, 0.0),
        },
        Obstacle { id: 11, shape: Shape::Sphere { radius_m: 0.05 }, pose: Pose::translation(5.0, 5.0, 0.0) },
    ];
    let set = ObstacleSet::new(&obstacles).unwrap();
    let mut out = Vec::with_capacity(64);
    arm_obstacle_proximities(&geom, &set, 0.5, &mut out);
    let nearest = |id: u32| {
        out.iter()
            .filter(|p| matches!(p.other, Other::Obstacle(k) if set.id(k) == id))
            .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
            .copied()
    };
    let s = nearest(7).unwrap();
    assert!((s.distance_m - (0.2 - 0.05 - 0.015)).abs() < 1e-12, "{}", s.distance_m);
    assert!((s.normal - v(0.0, -1.0, 0.0)).norm() < 1e-12);
    let b = nearest(8).unwrap();
    assert!((b.distance_m - (0.25 - 0.05 - 0.015)).abs() < 1e-9, "{}", b.distance_m);
    assert!((b.normal - v(0.0, 1.0, 0.0)).norm() < 1e-9);
    let h = nearest(9).unwrap();
    assert!((h.distance_m - (0.3 - 0.05 - 0.015)).abs() < 1e-9, "{}", h.distance_m);
    let c = nearest(10).unwrap();
    assert!((c.distance_m - (0.1 - 0.02 - 0.015)).abs() < 1e-12);
    assert!(nearest(11).is_none(), "beyond the cut-off");
    // Penetration into a box is reported with negative distance.
    let set = ObstacleSet::new(&[Obstacle {
        id: 1,
        shape: Shape::Box { half_extents_m: v(0.05, 0.05, 0.05) },
        pose: Pose::translation(0.3, 0.06, 0.0),
    }])
    .unwrap();
    out.clear();
    arm_obstacle_proximities(&geom, &set, 0.1, &mut out);
    let p = out.iter().min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)).unwrap();
    assert!((p.distance_m - (-(0.015 - 0.01))).abs() < 1e-9, "{}", p.distance_m);
    assert!((p.normal - v(0.0, -1.0, 0.0)).norm() < 1e-9);
}

#[test]
fn bad_obstacles_are_rejected() {
    let bad = [
        Shape::Sphere { radius_m: -1.0 },
        Shape::Sphere { radius_m: f64::NAN },
        Shape::Box { half_extents_m: v(0.1, 0.0, 0.1) },
        Shape::ConvexHull { points_m: vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0)] },
    ];
    for shape in bad {
        assert!(
            ObstacleSet::new(&[Obstacle { id: 3, shape: shape.clone(), pose: Pose::IDENTITY }]).is_err(),
            "{shape:?}"
        );
    }
    let nan_pose = Pose::translation(f64::NAN, 0.0, 0.0);
    assert!(ObstacleSet::new(&[Obstacle { id: 3, shape: Shape::Sphere { radius_m: 0.1 }, pose: nan_pose }]).is_err());
    // A non-finite velocity is refused with the obstacle's id and the value; the old one stays.
    let mut set =
        ObstacleSet::new(&[Obstacle { id: 3, shape: Shape::Sphere { radius_m: 0.1 }, pose: Pose::IDENTITY }]).unwrap();
    assert_eq!(set.velocity(0), v(0.0, 0.0, 0.0), "zero unless set");
    set.set_velocity(0, &v(0.1, 0.0, 0.0)).unwrap();
    let e = set.set_velocity(0, &v(0.0, f64::NAN, 0.0)).unwrap_err();
    assert!(e.to_string().contains("obstacle 3") && e.to_string().contains("NaN"), "{e}");
    assert_eq!(set.velocity(0), v(0.1, 0.0, 0.0));
}

#[test]
fn dual_lwr_arms_see_each_other() {
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let (a, b) = (&cell.arms[0], &cell.arms[1]);
    let (mut da, mut db) = (ArmData::new(a), ArmData::new(b));
    // Lean both arms towards each other (left base at y = +0.4 leans to −y).
    let h = std::f64::consts::FRAC_PI_2;
    a.forward_kinematics(&mut da, &[h, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
    b.forward_kinematics(&mut db, &[h, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let (mut ga, mut gb) = (ArmGeometry::new(a), ArmGeometry::new(b));
    ga.update(&da);
    gb.update(&db);
    let mut out = Vec::with_capacity(64);
    arm_arm_proximities(&ga, &gb, 1.0, &mut out);
    let p = out.iter().min_by(|x, y| x.distance_m.total_cmp(&y.distance_m)).unwrap();
    assert!(p.distance_m < 0.3, "leaning arms are close: {}", p.distance_m);
    assert!(p.normal.y > 0.5, "left arm is pushed to +y: {:?}", p.normal);
    // Symmetric: the same distance seen from the other arm.
    let mut back = Vec::with_capacity(64);
    arm_arm_proximities(&gb, &ga, 1.0, &mut back);
    let q = back.iter().min_by(|x, y| x.distance_m.total_cmp(&y.distance_m)).unwrap();
    assert!((p.distance_m - q.distance_m).abs() < 1e-12);
    assert!((p.normal + q.normal).norm() < 1e-9);
}

#[test]
fn broad_phase_skips_far_obstacles() {
    // Far obstacles yield no proximity, near ones are all found, and the result is the
    // same as the brute-force minimum over capsules.
    let (_, geom) = lab_arm_at(&[0.3, -0.5, 0.8, 0.2]);
    let mut obstacles = Vec::new();
    for k in 0..50u32 {
        let a = k as f64 * 0.7;
        let r = 0.2 + 0.04 * (k % 10) as f64;
        obstacles.push(Obstacle {
            id: k,
            shape: Shape::Sphere { radius_m: 0.02 },
            pose: Pose::translation(r * a.cos(), r * a.sin(), 0.0),
        });
    }
    let set = ObstacleSet::new(&obstacles).unwrap();
    let mut out = Vec::with_capacity(512);
    arm_obstacle_proximities(&geom, &set, 0.1, &mut out);
    for (k, o) in obstacles.iter().enumerate() {
        let c = o.pose.p;
        let brute = geom
            .capsules()
            .iter()
            .map(|&(link, a, b, r)| (link, capsule_distance(&a, &b, r, &c, &c, 0.02).distance_m))
            .collect::<Vec<_>>();
        for link in 0..4 {
            let best = brute.iter().filter(|x| x.0 == link).map(|x| x.1).fold(f64::INFINITY, f64::min);
            let found = out.iter().find(|p| p.link == link && p.other == Other::Obstacle(k));
            match found {
                Some(p) => assert!((p.distance_m - best).abs() < 1e-12 && best < 0.1),
                None => assert!(best >= 0.1, "obstacle {k} link {link} at {best} missed"),
            }
        }
    }
}
