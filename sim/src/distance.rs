//! Distances between link capsules and obstacles, and between the links of two arms.
//!
//! For every pair the result is the paper's distance vector `d_o` (section 4, Fig. 1):
//! the closest points on the robot (`A_o`, the critical point) and on the other body, the
//! unit direction `n_o = d_o / ‖d_o‖` pointing from the other body towards the robot (the
//! direction that increases the distance, eq. (15)), and the signed distance, negative by
//! the penetration depth when the two overlap. `d_o = distance_m · n_o` when separated.
//!
//! Narrow phase via parry: capsule/sphere pairs use its segment–segment closest points;
//! boxes and convex hulls use its contact query (GJK, EPA when penetrating). A broad phase
//! of axis-aligned boxes inflated by the query cut-off skips every pair that cannot be
//! within the cut-off, so 50 far obstacles cost 50 box tests per link, not 50 queries; from
//! [`INDEXED_FROM`] obstacles on, a bounding-volume hierarchy over their boxes ([`index`]) finds the
//! overlapping ones without testing every box. Each (link, obstacle) pair is computed once
//! over the link's capsules, so the cost grows linearly with the obstacles near the arm.
//! parry's math is glam; the conversion happens only in this module.

mod arms;
mod index;
mod obstacles;
pub use arms::arm_arm_proximities;
pub use index::INDEXED_FROM;
pub use obstacles::{arm_obstacle_proximities, each_arm_obstacle_proximity};

use nalgebra::Vector3;
use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::{self as pshape, SegmentPointLocation};

use crate::kinematics::ArmData;
use crate::model::ArmModel;
use crate::spatial::Pose;

/// Obstacle geometry, in the obstacle's own frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A sphere centred on the frame origin.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// A capsule along the frame's z axis, centred on the origin.
    Capsule {
        /// Half the length of the core segment (m).
        half_length_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
    /// A box centred on the frame origin.
    Box {
        /// Half extents along x, y, z (m).
        half_extents_m: Vector3<f64>,
    },
    /// The convex hull of points given in the obstacle frame.
    ConvexHull {
        /// The points (m); at least four, not coplanar.
        points_m: Vec<Vector3<f64>>,
    },
}

/// An obstacle in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Caller's identifier.
    pub id: u32,
    /// Geometry.
    pub shape: Shape,
    /// World pose of the obstacle frame.
    pub pose: Pose,
}

/// What was wrong with an obstacle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A dimension is not a positive finite number.
    #[error("obstacle {id}: {what} = {value} must be positive and finite")]
    BadDimension {
        /// Obstacle id.
        id: u32,
        /// Which dimension.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The convex hull could not be built.
    #[error("obstacle {id}: the convex hull of {points} points is degenerate (need ≥ 4 finite, non-coplanar points)")]
    DegenerateHull {
        /// Obstacle id.
        id: u32,
        /// Number of points given.
        points: usize,
    },
    /// The pose holds NaN or infinity.
    #[error("obstacle {id}: pose is not finite")]
    NonFinitePose {
        /// Obstacle id.
        id: u32,
    },
    /// The velocity holds NaN or infinity.
    #[error("obstacle {id}: velocity {velocity_m_s:?} m/s is not finite")]
    NonFiniteVelocity {
        /// Obstacle id.
        id: u32,
        /// The offending velocity (m/s).
        velocity_m_s: [f64; 3],
    },
}

#[derive(Debug, Clone)]
enum Prepared {
    /// Core segment (world) and radius: spheres and capsules.
    Swept {
        a: Vector3<f64>,
        b: Vector3<f64>,
        r: f64,
    },
    Cuboid(pshape::Cuboid),
    Hull(pshape::ConvexPolyhedron),
}

#[derive(Debug, Clone)]
struct PreparedObstacle {
    id: u32,
    local: Prepared,
    /// The same in world coordinates (segments) — equal to `local` for boxes/hulls.
    world: Prepared,
    pose: PPose,
    aabb_min: Vector3<f64>,
    aabb_max: Vector3<f64>,
    /// A sphere around the obstacle (world): centre and radius, for a cheap lower bound on
    /// its distance before the exact query.
    bound_c: Vector3<f64>,
    bound_r: f64,
    /// Translational velocity of the obstacle (world, m/s): zero unless set.
    velocity_m_s: Vector3<f64>,
}

/// Obstacles prepared for repeated queries: shapes converted once, poses updatable
/// without allocation.
#[derive(Debug, Clone, Default)]
pub struct ObstacleSet {
    items: Vec<PreparedObstacle>,
    /// The hierarchy over the items' boxes, from [`INDEXED_FROM`] items on.
    index: Option<index::Index>,
}

fn to_p(v: &Vector3<f64>) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

fn from_p(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

fn to_ppose(p: &Pose) -> PPose {
    let m = parry3d_f64::math::Mat3::from_cols(
        PVec::new(p.r[(0, 0)], p.r[(1, 0)], p.r[(2, 0)]),
        PVec::new(p.r[(0, 1)], p.r[(1, 1)], p.r[(2, 1)]),
        PVec::new(p.r[(0, 2)], p.r[(1, 2)], p.r[(2, 2)]),
    );
    PPose::from_parts(to_p(&p.p), parry3d_f64::math::Rotation::from_mat3(&m))
}

fn positive(id: u32, what: &'static str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 { Ok(()) } else { Err(GeometryError::BadDimension { id, what, value }) }
}

impl ObstacleSet {
    /// Prepare `obstacles`. Fails on non-positive dimensions, non-finite poses and
    /// degenerate hulls.
    pub fn new(obstacles: &[Obstacle]) -> Result<Self, GeometryError> {
        let mut items = Vec::with_capacity(obstacles.len());
        for o in obstacles {
            let local = match &o.shape {
                Shape::Sphere { radius_m } => {
                    positive(o.id, "radius_m", *radius_m)?;
                    Prepared::Swept { a: Vector3::zeros(), b: Vector3::zeros(), r: *radius_m }
                }
                Shape::Capsule { half_length_m, radius_m } => {
                    positive(o.id, "radius_m", *radius_m)?;
                    if !(half_length_m.is_finite() && *half_length_m >= 0.0) {
                        return Err(GeometryError::BadDimension {
                            id: o.id,
                            what: "half_length_m",
                            value: *half_length_m,
                        });
                    }
                    let h = Vector3::new(0.0, 0.0, *half_length_m);
                    Prepared::Swept { a: -h, b: h, r: *radius_m }
                }
                Shape::Box { half_extents_m } => {
                    for v in half_extents_m.iter() {
                        positive(o.id, "half_extents_m", *v)?;
                    }
                    Prepared::Cuboid(pshape::Cuboid::new(to_p(half_extents_m)))
                }
                Shape::ConvexHull { points_m } => {
                    let pts: Vec<PVec> = points_m.iter().map(to_p).collect();
                    if pts.len() < 4 || !points_m.iter().all(|p| p.iter().all(|x| x.is_finite())) {
                        return Err(GeometryError::DegenerateHull { id: o.id, points: pts.len() });
                    }
                    let hull = pshape::ConvexPolyhedron::from_convex_hull(&pts)
                        .ok_or(GeometryError::DegenerateHull { id: o.id, points: pts.len() })?;
                    Prepared::Hull(hull)
                }
            };
            items.push(PreparedObstacle {
                id: o.id,
                world: local.clone(),
                local,
                pose: PPose::IDENTITY,
                aabb_min: Vector3::zeros(),
                aabb_max: Vector3::zeros(),
                bound_c: Vector3::zeros(),
                bound_r: 0.0,
                velocity_m_s: Vector3::zeros(),
            });
        }
        let mut set = Self { items, index: None };
        for (i, o) in obstacles.iter().enumerate() {
            set.set_pose(i, &o.pose)?;
        }
        if set.items.len() >= INDEXED_FROM {
            set.index = Some(index::Index::new(set.items.iter().map(|o| (&o.aabb_min, &o.aabb_max))));
        }
        Ok(set)
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The caller's id of obstacle `i`.
    pub fn id(&self, i: usize) -> u32 {
        self.items[i].id
    }

    /// Bring the broad phase's hierarchy up to date after [`ObstacleSet::set_pose`] calls
    /// (no allocation). Until then the queries test every obstacle's box: right, but slower
    /// for large sets.
    pub fn refit(&mut self) {
        if let Some(ix) = &mut self.index {
            ix.refit();
        }
    }

    /// Translational velocity of obstacle `i` (world, m/s; zero unless set).
    pub fn velocity(&self, i: usize) -> Vector3<f64> {
        self.items[i].velocity_m_s
    }

    /// Set the translational velocity of obstacle `i` (world, m/s): what a controller
    /// predicts distances with. A rotating obstacle's points move otherwise; the velocity
    /// is its frame origin's.
    pub fn set_velocity(&mut self, i: usize, velocity_m_s: &Vector3<f64>) -> Result<(), GeometryError> {
        let item = &mut self.items[i];
        if !velocity_m_s.iter().all(|x| x.is_finite()) {
            return Err(GeometryError::NonFiniteVelocity { id: item.id, velocity_m_s: (*velocity_m_s).into() });
        }
        item.velocity_m_s = *velocity_m_s;
        Ok(())
    }

    /// Move obstacle `i` to `pose` (no allocation); call [`ObstacleSet::refit`] after the
    /// moves of a step.
    pub fn set_pose(&mut self, i: usize, pose: &Pose) -> Result<(), GeometryError> {
        let item = &mut self.items[i];
        if !pose.r.iter().chain(pose.p.iter()).all(|x| x.is_finite()) {
            return Err(GeometryError::NonFinitePose { id: item.id });
        }
        item.pose = to_ppose(pose);
        match &item.local {
            Prepared::Swept { a, b, r } => {
                let (wa, wb) = (pose.transform_point(a), pose.transform_point(b));
                item.aabb_min = wa.inf(&wb).add_scalar(-r);
                item.aabb_max = wa.sup(&wb).add_scalar(*r);
                item.world = Prepared::Swept { a: wa, b: wb, r: *r };
                item.bound_c = 0.5 * (wa + wb);
                item.bound_r = 0.5 * (wb - wa).norm() + r;
            }
            Prepared::Cuboid(c) => {
                let aabb = pshape::Shape::compute_aabb(c, &item.pose);
                (item.aabb_min, item.aabb_max) = (from_p(aabb.mins), from_p(aabb.maxs));
            }
            Prepared::Hull(h) => {
                let aabb = pshape::Shape::compute_aabb(h, &item.pose);
                (item.aabb_min, item.aabb_max) = (from_p(aabb.mins), from_p(aabb.maxs));
            }
        }
        if !matches!(item.local, Prepared::Swept { .. }) {
            item.bound_c = 0.5 * (item.aabb_min + item.aabb_max);
            item.bound_r = 0.5 * (item.aabb_max - item.aabb_min).norm();
        }
        if let Some(ix) = &mut self.index {
            ix.update(i, &item.aabb_min, &item.aabb_max);
        }
        Ok(())
    }
}

/// The other body of a [`Proximity`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Other {
    /// Obstacle at this index of the [`ObstacleSet`] (see [`ObstacleSet::id`]).
    Obstacle(usize),
    /// Link of another arm.
    Link(usize),
}

/// The closest approach between one link and one other body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Link index on the robot.
    pub link: usize,
    /// The other body.
    pub other: Other,
    /// Signed distance (m): negative when penetrating (by the penetration depth).
    pub distance_m: f64,
    /// Closest point on the robot, world (the critical point `A_o`).
    pub point_robot: Vector3<f64>,
    /// Closest point on the other body, world.
    pub point_other: Vector3<f64>,
    /// Unit direction from the other body towards the robot (`n_o`).
    pub normal: Vector3<f64>,
}

impl Proximity {
    /// The distance vector `d_o = distance_m · n_o` (eq. (15)).
    pub fn d_o(&self) -> Vector3<f64> {
        self.normal * self.distance_m
    }
}

/// World capsules of one arm's links, refreshed from forward kinematics.
#[derive(Debug, Clone)]
pub struct ArmGeometry {
    /// Per collider: (link index, world a, world b, radius).
    capsules: Vec<(usize, Vector3<f64>, Vector3<f64>, f64)>,
    /// Per collider, its bounds for the broad phase (refreshed with the capsules).
    bounds: Vec<CapsuleBound>,
    local: Vec<(usize, Vector3<f64>, Vector3<f64>, f64)>,
    links: usize,
}

/// A capsule's bounds, computed once per pose rather than once per obstacle tested: the
/// segment's box (grown by the radius and the cut-off when tested) and a ball around the
/// whole capsule.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct CapsuleBound {
    /// Corners of the core segment's box (world).
    pub(crate) lo: Vector3<f64>,
    pub(crate) hi: Vector3<f64>,
    /// The ball: centre (the segment's middle) and radius (half the segment plus the
    /// capsule's).
    pub(crate) c: Vector3<f64>,
    pub(crate) r: f64,
}

impl CapsuleBound {
    fn of(a: &Vector3<f64>, b: &Vector3<f64>, r: f64) -> Self {
        Self { lo: a.inf(b), hi: a.sup(b), c: 0.5 * (a + b), r: 0.5 * (b - a).norm() + r }
    }
}

impl ArmGeometry {
    /// The capsules of `model` (links only; base colliders are static and listed with
    /// link index `usize::MAX`).
    pub fn new(model: &ArmModel) -> Self {
        let mut local = Vec::new();
        for (i, l) in model.links.iter().enumerate() {
            for c in &l.colliders {
                local.push((i, c.a, c.b, c.radius_m));
            }
        }
        let bounds = local.iter().map(|c| CapsuleBound::of(&c.1, &c.2, c.3)).collect();
        Self { capsules: local.clone(), bounds, local, links: model.dof() }
    }

    /// Move the capsules to the link poses of `data` (after forward kinematics).
    pub fn update(&mut self, data: &ArmData) {
        for ((w, l), bound) in self.capsules.iter_mut().zip(&self.local).zip(&mut self.bounds) {
            let pose = &data.link_pose[l.0];
            w.1 = pose.transform_point(&l.1);
            w.2 = pose.transform_point(&l.2);
            *bound = CapsuleBound::of(&w.1, &w.2, w.3);
        }
    }

    /// Number of links.
    pub fn links(&self) -> usize {
        self.links
    }

    /// Core segment of the first capsule of `link` (world); a unit segment along x at the
    /// origin when the link has none.
    pub fn link_segment(&self, link: usize) -> (Vector3<f64>, Vector3<f64>) {
        self.capsules.iter().find(|c| c.0 == link).map(|c| (c.1, c.2)).unwrap_or((Vector3::zeros(), Vector3::x()))
    }

    /// World capsules: (link, a, b, radius).
    pub fn capsules(&self) -> &[(usize, Vector3<f64>, Vector3<f64>, f64)] {
        &self.capsules
    }
}

/// (signed distance, point on the robot, point on the other body, unit normal).
type Hit = (f64, Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// Closest points of two segments (parry) and the signed distance of the capsules.
#[inline]
fn capsule_capsule(
    a1: &Vector3<f64>,
    b1: &Vector3<f64>,
    r1: f64,
    a2: &Vector3<f64>,
    b2: &Vector3<f64>,
    r2: f64,
) -> Hit {
    let (pa1, pb1, pa2, pb2) = (to_p(a1), to_p(b1), to_p(a2), to_p(b2));
    let (l1, l2) = query::closest_points::closest_points_segment_segment_with_locations_nD((&pa1, &pb1), (&pa2, &pb2));
    let at = |loc: SegmentPointLocation, a: &Vector3<f64>, b: &Vector3<f64>| match loc {
        SegmentPointLocation::OnVertex(0) => *a,
        SegmentPointLocation::OnVertex(_) => *b,
        SegmentPointLocation::OnEdge([wa, wb]) => a * wa + b * wb,
    };
    let c1 = at(l1, a1, b1);
    let c2 = at(l2, a2, b2);
    let delta = c1 - c2;
    let core = delta.norm();
    let normal = if core > 1e-12 {
        delta / core
    } else {
        // Core segments intersect: push along any direction normal to the robot segment.
        let axis = b1 - a1;
        let trial =
            if axis.cross(&Vector3::z()).norm() > 1e-9 { axis.cross(&Vector3::z()) } else { axis.cross(&Vector3::x()) };
        if trial.norm() > 1e-12 { trial.normalize() } else { Vector3::x() }
    };
    (core - r1 - r2, c1 - normal * r1, c2 + normal * r2, normal)
}

#[inline]
fn aabb_overlap(min1: &Vector3<f64>, max1: &Vector3<f64>, min2: &Vector3<f64>, max2: &Vector3<f64>) -> bool {
    min1.x <= max2.x && min2.x <= max1.x && min1.y <= max2.y && min2.y <= max1.y && min1.z <= max2.z && min2.z <= max1.z
}

fn parry_contact(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    r: f64,
    pose: &PPose,
    shape: &dyn pshape::Shape,
    cutoff_m: f64,
) -> Option<Hit> {
    let cap = pshape::Capsule::new(to_p(a), to_p(b), r);
    let c = query::contact(&PPose::IDENTITY, &cap, pose, shape, cutoff_m.max(0.0)).ok().flatten()?;
    (c.dist < cutoff_m).then(|| (c.dist, from_p(c.point1), from_p(c.point2), -from_p(c.normal1)))
}

/// Keep the nearest of the results for one (link, other) pair: the other arm has a few
/// links, so a search among the link's results is short.
fn keep_nearest(out: &mut Vec<Proximity>, start: usize, p: Proximity) {
    if let Some(existing) = out[start..].iter_mut().find(|e| e.link == p.link && e.other == p.other) {
        if p.distance_m < existing.distance_m {
            *existing = p;
        }
    } else {
        out.push(p);
    }
}

/// Signed distance between two capsules (exposed for benchmarks and tests).
pub fn capsule_distance(
    a1: &Vector3<f64>,
    b1: &Vector3<f64>,
    r1: f64,
    a2: &Vector3<f64>,
    b2: &Vector3<f64>,
    r2: f64,
) -> Proximity {
    let (d, pr, po, n) = capsule_capsule(a1, b1, r1, a2, b2, r2);
    Proximity { link: 0, other: Other::Link(0), distance_m: d, point_robot: pr, point_other: po, normal: n }
}
