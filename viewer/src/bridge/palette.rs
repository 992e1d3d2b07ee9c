//! Colours of the scene and conversions to Rerun's `f32` vectors.

use nalgebra::Vector3;
use rerun::Color;

/// An opaque colour, usable in constants.
pub(super) const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color(rerun::datatypes::Rgba32::from_unmultiplied_rgba(r, g, b, 255))
}

pub(super) const GREY: Color = rgb(150, 150, 150);
pub(super) const YELLOW: Color = rgb(230, 210, 60);
pub(super) const ORANGE: Color = rgb(240, 140, 30);
pub(super) const RED: Color = rgb(230, 40, 40);
pub(super) const ARM_COLORS: [Color; 4] =
    [rgb(90, 140, 230), rgb(120, 190, 120), rgb(190, 120, 200), rgb(200, 170, 100)];

/// Green (0) to red (1) for an activation.
pub(super) fn activation_color(a: f64) -> Color {
    let a = a.clamp(0.0, 1.0);
    rgb((60.0 + 180.0 * a) as u8, (200.0 - 160.0 * a) as u8, 60)
}

pub(super) fn v3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

pub(super) fn a3(v: &[f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activation_colours_go_from_green_to_red() {
        assert_eq!(activation_color(0.0), rgb(60, 200, 60));
        assert_eq!(activation_color(1.0), rgb(240, 40, 60));
        assert_eq!(activation_color(7.0), activation_color(1.0));
    }
}
