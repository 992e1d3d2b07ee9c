//! Orientations on the wire are unit quaternions in the order x, y, z, w
//! (`orientation_xyzw`, as ROS and Foxglove write them); nalgebra's `Quaternion::new` takes
//! w first. The two conversions, written once (feature `nalgebra`).

use nalgebra::{Quaternion, UnitQuaternion};

/// The rotation of `xyzw` (x, y, z, w), normalised.
pub fn unit_quaternion(xyzw: &[f64; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = *xyzw;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

/// `q` as the wire writes it: x, y, z, w.
pub fn xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_order_is_x_y_z_w_both_ways() {
        // A quarter turn about z: (0, 0, sin 45°, cos 45°).
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let q = unit_quaternion(&[0.0, 0.0, s, s]);
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert_eq!(xyzw(&UnitQuaternion::identity()), [0.0, 0.0, 0.0, 1.0]);
        let back = xyzw(&unit_quaternion(&[0.0, 0.0, 2.0 * s, 2.0 * s]));
        assert!(back.iter().zip([0.0, 0.0, s, s]).all(|(a, b)| (a - b).abs() < 1e-12), "{back:?}");
    }
}
