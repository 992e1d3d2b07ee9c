//! The math's types and the wire's: the one conversion each way between the obstacle shape
//! of the distances ([`Shape`]) and of the messages and scenario files
//! ([`protocol::ShapeMsg`]).

use nalgebra::Vector3;

use crate::distance::Shape;

/// The wire's shape (also the scenario files'), for a shape of the math.
impl From<&Shape> for protocol::ShapeMsg {
    fn from(s: &Shape) -> Self {
        match s {
            Shape::Sphere { radius_m } => Self::Sphere { radius_m: *radius_m },
            Shape::Capsule { half_length_m, radius_m } => {
                Self::Capsule { half_length_m: *half_length_m, radius_m: *radius_m }
            }
            Shape::Box { half_extents_m } => Self::Box { half_extents_m: (*half_extents_m).into() },
            Shape::ConvexHull { points_m } => Self::Hull { points_m: points_m.iter().map(|p| (*p).into()).collect() },
        }
    }
}

/// The math's shape of a shape from the wire or a scenario file (validated when an
/// obstacle set is built from it).
impl From<&protocol::ShapeMsg> for Shape {
    fn from(s: &protocol::ShapeMsg) -> Self {
        use protocol::ShapeMsg as M;
        match s {
            M::Sphere { radius_m } => Shape::Sphere { radius_m: *radius_m },
            M::Capsule { half_length_m, radius_m } => {
                Shape::Capsule { half_length_m: *half_length_m, radius_m: *radius_m }
            }
            M::Box { half_extents_m } => Shape::Box { half_extents_m: Vector3::from(*half_extents_m) },
            M::Hull { points_m } => {
                Shape::ConvexHull { points_m: points_m.iter().map(|p| Vector3::from(*p)).collect() }
            }
        }
    }
}
