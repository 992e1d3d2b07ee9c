//! Drawing the cases of a family from a seed (a SplitMix64 stream, so a seed gives the same
//! case on every machine): a task, the arm's motion along it without avoidance (run), an
//! obstacle placed on a link at a moment of that motion (so the arm would hit it), 0–4 more
//! anywhere in the workspace, then the checks of [`super`]: run without avoidance it hits,
//! it starts clear, and its class.

use avoidance::Method;
use nalgebra::Vector3;
use protocol::ShapeMsg;
use sim::distance::{ArmGeometry, Shape};
use sim::{ArmData, Pose};
use vision::SplitMix64;

use super::{CONFLICT_CLEARANCE_M, Case, Class, FEASIBLE_CLEARANCE_M, Family, Runner, START_CLEARANCE_M, no_avoidance};
use crate::path::{Reference, TaskPath};
use crate::spec::{ArmSpec, ObstacleSpec, PathSpec, PlotSpec, Scenario};
use crate::{RunError, ScenarioError};

/// Arm 0's joint positions at every control step of a run, with the step times.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time of each step (s).
    pub t_s: Vec<f64>,
    /// Joint positions of arm 0 at each step (rad).
    pub q: Vec<Vec<f64>>,
}

/// Candidates drawn for one seed before giving up.
const MAX_TRIES: u32 = 60;

/// The family's stream of a seed ([`SplitMix64`], seeded per family).
struct Rng(SplitMix64);

impl Rng {
    fn new(family: Family, seed: u64) -> Self {
        Rng(SplitMix64::from_state(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (family as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03),
        ))
    }
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0.uniform(lo, hi)
    }
    /// Uniform in 0..n.
    fn below(&mut self, n: usize) -> usize {
        self.0.below(n)
    }
    fn sign(&mut self) -> f64 {
        if self.0.next_u64() & 1 == 0 { 1.0 } else { -1.0 }
    }
    fn unit(&mut self, planar: bool) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                if planar { 0.0 } else { self.range(-1.0, 1.0) },
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

/// The case of `family` drawn from `seed`, or why none could be (every candidate of
/// [`MAX_TRIES`] rejected, or a run failed). `run` runs a scenario to its end.
pub fn generate(family: Family, seed: u64, run: &mut Runner<'_>) -> Result<Case, RunError> {
    let mut rng = Rng::new(family, seed);
    for rejected in 0..MAX_TRIES {
        let base = match family {
            Family::Planar => planar_task(&mut rng),
            Family::Lwr => lwr_task(&mut rng),
            Family::DualLwr => dual_task(&mut rng),
        };
        let mut s = base;
        s.name = format!("{}-{seed}", family.label());
        s.controller = no_avoidance();
        if family == Family::DualLwr {
            // The arms are each other's obstacles: kept when they collide without avoidance.
            let Ok((r, _)) = run(&s) else { continue };
            let (Some(min), Some(&first)) = (r.metrics.min_inter_arm_distance_m, r.series.inter_arm_m.first()) else {
                continue;
            };
            if min < 0.0 && first >= START_CLEARANCE_M {
                return Ok(Case { family, seed, class: Class::JointSpace, scenario: s, rejected, penetration_m: -min });
            }
            continue;
        }
        // The motion without obstacles, then obstacles placed on it.
        let Ok((_, trace)) = run(&s) else { continue };
        let Ok(cell) = s.cell() else { continue };
        let model = &cell.arms[0];
        let planar = family == Family::Planar;
        let Some(hitter) = place_on_arm(&mut rng, model, &trace, &s, planar) else { continue };
        s.obstacles.push(hitter);
        for _ in 0..rng.below(5) {
            s.obstacles.push(anywhere(&mut rng, family));
        }
        for (i, o) in s.obstacles.iter_mut().enumerate() {
            o.id = Some(i as u32);
        }
        let Ok((r, _)) = run(&s) else { continue };
        let (Some(min), Some(&first)) = (r.metrics.min_distance_m, r.series.min_distance_m.first()) else {
            continue;
        };
        if !(min < 0.0 && first >= START_CLEARANCE_M) {
            continue;
        }
        let Ok(clearance) = path_clearance(&s) else { continue };
        let class = if clearance >= FEASIBLE_CLEARANCE_M {
            Class::Feasible
        } else if clearance <= CONFLICT_CLEARANCE_M {
            Class::Conflicting
        } else {
            continue;
        };
        let case = Case { family, seed, class, scenario: s, rejected, penetration_m: -min };
        // The arm is redundant: how it moves in the task's null space depends on the level
        // of control, so "without avoidance" is also asked of the torque level (CF, which
        // senses nothing, with its own arm scaling): both must hit.
        let Ok(cf) = super::for_method(&case, Method::Cf) else { continue };
        let Ok((r, _)) = run(&cf) else { continue };
        if r.metrics.min_distance_m.is_some_and(|d| d < 0.0) {
            return Ok(case);
        }
    }
    Err(RunError::Setup(
        ScenarioError::Invalid {
            scenario: format!("{}-{seed}", family.label()),
            message: format!("no case kept in {MAX_TRIES} candidates"),
        }
        .into(),
    ))
}

fn scenario(robot: &str, duration_s: f64, rate_hz: f64, arms: Vec<ArmSpec>) -> Scenario {
    Scenario {
        name: String::new(),
        description: String::new(),
        robot: robot.into(),
        duration_s,
        control_rate_hz: rate_hz,
        substeps: 4,
        controller: no_avoidance(),
        contact: Default::default(),
        arms,
        obstacles: Vec::new(),
        bases: None,
        human: None,
        camera: None,
        plot: PlotSpec::default(),
        dir: None,
    }
}

fn arm(q0_rad: Vec<f64>, task: TaskPath) -> ArmSpec {
    ArmSpec { q0_rad, task, solve_ik: true, torque_limit_scale: 1.0, mass_scale: 1.0 }
}

/// The lab arm on the Fig. 4 line (endpoints moved), a circle, or the path of section 6.1.
fn planar_task(rng: &mut Rng) -> Scenario {
    let q0 = vec![-0.6, 1.2, 0.9, 0.6];
    let (task, duration_s) = match rng.below(3) {
        0 => {
            let (x, y) = (rng.range(0.38, 0.5), rng.range(0.2, 0.28) * rng.sign());
            let line = TaskPath::Line {
                from_m: [x, y, 0.0],
                to_m: [x + rng.range(-0.05, 0.05), -y, 0.0],
                accel_m_s2: 4.0,
                max_velocity_m_s: 0.4,
                start_s: 0.2,
            };
            (line, 2.0)
        }
        1 => {
            let period_s = rng.range(2.0, 3.0);
            let circle = TaskPath::Circle {
                center_m: [rng.range(0.38, 0.45), rng.range(-0.05, 0.05), 0.0],
                radius_m: rng.range(0.08, 0.14),
                period_s,
                phase_rad: rng.range(0.0, std::f64::consts::TAU),
            };
            (circle, period_s + 0.3)
        }
        _ => (TaskPath::PaperPath, 8.0),
    };
    scenario("lab-arm", duration_s, 400.0, vec![arm(q0, task)])
}

/// One LWR on a Cartesian line in front of it.
fn lwr_task(rng: &mut Rng) -> Scenario {
    let q0 = vec![0.0, 0.6, 0.0, -1.2, 0.0, 0.6, 0.0];
    let (x, y, z) = (rng.range(0.45, 0.6), rng.range(0.2, 0.35) * rng.sign(), rng.range(0.35, 0.65));
    let task = TaskPath::Line {
        from_m: [x, y, z],
        to_m: [x + rng.range(-0.1, 0.1), -y, z + rng.range(-0.15, 0.15)],
        accel_m_s2: 2.0,
        max_velocity_m_s: 0.3,
        start_s: 0.2,
    };
    scenario("lwr", 3.0, 500.0, vec![arm(q0, task)])
}

/// The two LWRs of section 6.2, each on a joint-space oscillation about a random
/// configuration facing the other arm.
fn dual_task(rng: &mut Rng) -> Scenario {
    let mut arms = Vec::new();
    for side in [1.0, -1.0] {
        let center = vec![
            std::f64::consts::FRAC_PI_2 + rng.range(-0.3, 0.3),
            side * rng.range(0.3, 0.7),
            rng.range(-0.3, 0.3),
            side * rng.range(0.4, 0.9),
            0.0,
            rng.range(-0.5, 0.5),
            0.0,
        ];
        let amplitude =
            vec![rng.range(-0.2, 0.2), side * rng.range(0.3, 0.7), 0.0, side * rng.range(0.3, 0.8), 0.0, 0.0, 0.0];
        let task = TaskPath::JointOscillate { center_rad: center.clone(), amplitude_rad: amplitude, period_s: 4.0 };
        arms.push(arm(center, task));
    }
    scenario("dual-lwr", 6.0, 500.0, arms)
}

/// A sphere or a capsule (lab arm) or a sphere or a box (LWR) overlapping a link of the arm
/// at a moment of its motion without obstacles, static or moving so that it is there then.
fn place_on_arm(
    rng: &mut Rng,
    model: &sim::ArmModel,
    trace: &Trace,
    s: &Scenario,
    planar: bool,
) -> Option<ObstacleSpec> {
    // A moment after the start (the task moves from 0.2 s) and before the end.
    let steps: Vec<usize> =
        (0..trace.t_s.len()).filter(|&k| trace.t_s[k] > 0.3 && trace.t_s[k] < s.duration_s - 0.1).collect();
    let &k = steps.get(rng.below(steps.len().max(1)))?;
    let (t_s, q) = (trace.t_s[k], &trace.q[k]);
    let mut data = ArmData::new(model);
    model.forward_kinematics(&mut data, q);
    let mut geometry = ArmGeometry::new(model);
    geometry.update(&data);
    // Not the first link (at the base, where no avoidance can help) nor, on the LWR, the
    // second (the shoulder): the links that swing.
    let first_link = if planar { 1 } else { 2 };
    let caps: Vec<_> = geometry.capsules().iter().filter(|c| c.0 != usize::MAX && c.0 >= first_link).collect();
    let &&(_, a, b, r) = caps.get(rng.below(caps.len().max(1)))?;
    let on = a + (b - a) * rng.range(0.2, 1.0);
    let (shape, reach) = match (planar, rng.below(2)) {
        (_, 0) => {
            let radius_m = rng.range(0.02, 0.04);
            (ShapeMsg::Sphere { radius_m }, radius_m)
        }
        (true, _) => {
            let radius_m = rng.range(0.015, 0.03);
            (ShapeMsg::Capsule { half_length_m: rng.range(0.02, 0.05), radius_m }, radius_m)
        }
        (false, _) => {
            let h = [rng.range(0.02, 0.05), rng.range(0.02, 0.05), rng.range(0.02, 0.05)];
            (ShapeMsg::Box { half_extents_m: h }, h.iter().copied().fold(f64::INFINITY, f64::min))
        }
    };
    // Beside the link axis, overlapping the link.
    let side = rng.unit(planar);
    let along = (b - a).try_normalize(1e-9).unwrap_or(Vector3::x());
    let side = (side - along * along.dot(&side)).try_normalize(1e-9).unwrap_or(Vector3::z());
    let centre = on + side * ((r + reach) * rng.range(0.0, 0.6));
    let (path, offset) = match rng.below(3) {
        0 => (PathSpec::Static, Vector3::zeros()),
        1 => {
            let v = rng.unit(planar) * rng.range(0.02, 0.08);
            (PathSpec::Linear { velocity_m_s: v.into() }, v * t_s)
        }
        _ => {
            let amplitude = rng.unit(planar) * rng.range(0.02, 0.06);
            let period_s = rng.range(1.0, 3.0);
            let path = PathSpec::Oscillate { amplitude_m: amplitude.into(), period_s };
            (path, amplitude * (std::f64::consts::TAU * t_s / period_s).sin())
        }
    };
    let rpy_rad = if planar { [0.0; 3] } else { [rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), rng.range(-1.5, 1.5)] };
    Some(ObstacleSpec { id: None, shape, position_m: (centre - offset).into(), rpy_rad, path, force_sensor: false })
}

/// An obstacle anywhere in the workspace, static or moving.
fn anywhere(rng: &mut Rng, family: Family) -> ObstacleSpec {
    let planar = family == Family::Planar;
    let position = if planar {
        let (r, phi) = (rng.range(0.2, 0.7), rng.range(-2.5, 2.5));
        Vector3::new(r * phi.cos(), r * phi.sin(), 0.0)
    } else {
        Vector3::new(rng.range(0.2, 0.8), rng.range(-0.6, 0.6), rng.range(0.1, 1.0))
    };
    let shape = match (planar, rng.below(2)) {
        (_, 0) => ShapeMsg::Sphere { radius_m: rng.range(0.02, 0.04) },
        (true, _) => ShapeMsg::Capsule { half_length_m: rng.range(0.02, 0.05), radius_m: rng.range(0.015, 0.03) },
        (false, _) => {
            ShapeMsg::Box { half_extents_m: [rng.range(0.02, 0.05), rng.range(0.02, 0.05), rng.range(0.02, 0.05)] }
        }
    };
    let path = if rng.below(2) == 0 {
        PathSpec::Static
    } else {
        PathSpec::Linear { velocity_m_s: (rng.unit(planar) * rng.range(0.02, 0.06)).into() }
    };
    ObstacleSpec { id: None, shape, position_m: position.into(), rpy_rad: [0.0; 3], path, force_sensor: false }
}

/// The smallest clearance (m) between the desired end-effector path and any obstacle's
/// surface, both sampled every 10 ms over the run (moving obstacles where they are then).
fn path_clearance(s: &Scenario) -> Result<f64, RunError> {
    let setup = crate::build(s)?;
    let task = &setup.tasks[0];
    let mut best = f64::INFINITY;
    let n = (s.duration_s / 0.01).ceil() as usize;
    for k in 0..=n {
        let t = k as f64 * 0.01;
        let Reference::Cartesian(p, _, _) = task.sample(t) else { continue };
        for o in &setup.obstacles {
            let (pose, _) = o.path.pose(&o.obstacle.pose, t);
            best = best.min(surface_distance(&o.obstacle.shape, &pose, &p));
        }
    }
    Ok(best)
}

/// Signed distance from `p` to the surface of `shape` at `pose` (spheres, capsules, boxes;
/// a hull by its bounding sphere).
fn surface_distance(shape: &Shape, pose: &Pose, p: &Vector3<f64>) -> f64 {
    let local = pose.r.transpose() * (p - pose.p);
    match shape {
        Shape::Sphere { radius_m } => local.norm() - radius_m,
        Shape::Capsule { half_length_m, radius_m } => {
            let z = local.z.clamp(-half_length_m, *half_length_m);
            (local - Vector3::new(0.0, 0.0, z)).norm() - radius_m
        }
        Shape::Box { half_extents_m } => {
            let q = local.abs() - half_extents_m;
            let outside = q.sup(&Vector3::zeros()).norm();
            outside + q.max().min(0.0)
        }
        Shape::ConvexHull { points_m } => local.norm() - points_m.iter().map(|v| v.norm()).fold(0.0, f64::max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_depends_on_seed_and_family_only() {
        let draw = |f, s| {
            let mut r = Rng::new(f, s);
            (0..4).map(|_| r.0.next_u64()).collect::<Vec<_>>()
        };
        assert_eq!(draw(Family::Planar, 3), draw(Family::Planar, 3));
        assert_ne!(draw(Family::Planar, 3), draw(Family::Planar, 4));
        assert_ne!(draw(Family::Planar, 3), draw(Family::Lwr, 3));
    }

    #[test]
    fn surface_distances_of_the_shapes() {
        let at = Pose::translation(1.0, 0.0, 0.0);
        let p = Vector3::new(1.0, 0.5, 0.0);
        assert!((surface_distance(&Shape::Sphere { radius_m: 0.1 }, &at, &p) - 0.4).abs() < 1e-12);
        let cap = Shape::Capsule { half_length_m: 0.2, radius_m: 0.1 };
        assert!((surface_distance(&cap, &at, &Vector3::new(1.0, 0.0, 0.5)) - 0.2).abs() < 1e-12);
        assert!((surface_distance(&cap, &at, &p) - 0.4).abs() < 1e-12);
        let cube = Shape::Box { half_extents_m: Vector3::new(0.1, 0.2, 0.3) };
        assert!((surface_distance(&cube, &at, &p) - 0.3).abs() < 1e-12);
        assert!(
            (surface_distance(&cube, &at, &Vector3::new(1.0, 0.0, 0.0)) + 0.1).abs() < 1e-12,
            "inside: minus the depth"
        );
    }
}
