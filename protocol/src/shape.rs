//! The obstacle shape, the one shape type outside the math (`sim::distance::Shape`, with one
//! conversion each way in `sim`): on the wire, in scenario files and in JSON.
//!
//! Two encodings of the same type: binary formats (postcard, `is_human_readable() ==
//! false`) carry the variant index then the fields — the wire contract, pinned by golden
//! bytes; human-readable formats (TOML scenario files, JSON) name the kind,
//! `{ kind = "sphere", radius_m = 0.03 }`, and refuse unknown fields.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Obstacle geometry (obstacle frame, m).
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeMsg {
    /// Sphere centred on the frame origin.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// Capsule along the local z axis (a rod standing upright), centred on the origin.
    Capsule {
        /// Half the core length (m).
        half_length_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
    /// Box centred on the frame origin.
    Box {
        /// Half extents along x, y, z (m).
        half_extents_m: [f64; 3],
    },
    /// Convex hull of points (obstacle frame, m).
    Hull {
        /// The points.
        points_m: Vec<[f64; 3]>,
    },
}

/// The binary encoding: externally tagged, positional.
#[derive(Serialize, Deserialize)]
#[serde(remote = "ShapeMsg")]
enum Binary {
    Sphere { radius_m: f64 },
    Capsule { half_length_m: f64, radius_m: f64 },
    Box { half_extents_m: [f64; 3] },
    Hull { points_m: Vec<[f64; 3]> },
}

/// The human-readable encoding: `kind` names the variant.
#[derive(Serialize, Deserialize)]
#[serde(remote = "ShapeMsg", tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
enum Named {
    Sphere { radius_m: f64 },
    Capsule { half_length_m: f64, radius_m: f64 },
    Box { half_extents_m: [f64; 3] },
    Hull { points_m: Vec<[f64; 3]> },
}

impl Serialize for ShapeMsg {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() { Named::serialize(self, s) } else { Binary::serialize(self, s) }
    }
}

impl<'de> Deserialize<'de> for ShapeMsg {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        if d.is_human_readable() { Named::deserialize(d) } else { Binary::deserialize(d) }
    }
}
