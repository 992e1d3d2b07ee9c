//! The plane-to-plane map from image pixels to the table: `x ~ H·(u, v, 1)`. Fitted from
//! four or more correspondences by the normalised direct linear transform (Hartley &
//! Zisserman, Alg. 4.2): both point sets are shifted to their centroid and scaled to mean
//! distance √2, the 2n × 9 system `A·h = 0` is solved in least squares as the eigenvector
//! of `AᵀA` with the smallest eigenvalue, and the normalisation is undone.

use nalgebra::{Matrix3, SMatrix, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// Image → table homography (row-major 3 × 3, `h33` scaled to 1 where possible).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[[f64; 3]; 3]", into = "[[f64; 3]; 3]")]
pub struct Homography {
    h: Matrix3<f64>,
    inv: Matrix3<f64>,
}

/// Why a homography could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomographyError {
    /// Fewer than four correspondences.
    #[error("a homography needs at least 4 point pairs, {0} given")]
    TooFew(usize),
    /// A coordinate is NaN or infinite.
    #[error("point pair {index}: {what} {value:?} is not finite")]
    NotFinite {
        /// Index of the pair.
        index: usize,
        /// Which side.
        what: &'static str,
        /// The value.
        value: [f64; 2],
    },
    /// The points do not determine a homography (three or more on a line, repeated points).
    #[error("the {0} point pairs are degenerate (collinear or repeated points): no unique homography")]
    Degenerate(usize),
}

impl From<[[f64; 3]; 3]> for Homography {
    fn from(r: [[f64; 3]; 3]) -> Self {
        let h = Matrix3::from_fn(|i, j| r[i][j]);
        Self::from_matrix(h)
    }
}

impl From<Homography> for [[f64; 3]; 3] {
    fn from(h: Homography) -> Self {
        let m = h.h;
        [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]]
    }
}

fn normaliser(pts: &[[f64; 2]]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(x, y), p| (x + p[0] / n, y + p[1] / n));
    let mean_d = pts.iter().map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt()).sum::<f64>() / n;
    let s = if mean_d > 0.0 { std::f64::consts::SQRT_2 / mean_d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

fn apply(m: &Matrix3<f64>, p: [f64; 2]) -> Vector3<f64> {
    m * Vector3::new(p[0], p[1], 1.0)
}

impl Homography {
    /// The homography of a matrix (its inverse computed; a singular matrix maps nothing).
    pub fn from_matrix(h: Matrix3<f64>) -> Self {
        let h = if h[(2, 2)].abs() > 1e-12 { h / h[(2, 2)] } else { h };
        let inv = h.try_inverse().unwrap_or_else(Matrix3::zeros);
        Self { h, inv }
    }

    /// Whether the map has an inverse (a singular matrix, as from a corrupt file, maps
    /// nothing).
    pub fn is_invertible(&self) -> bool {
        self.inv != Matrix3::zeros() && self.inv.iter().all(|x| x.is_finite())
    }

    /// Fit the map taking `from[i]` to `to[i]` (least squares for more than four pairs).
    pub fn fit(from: &[[f64; 2]], to: &[[f64; 2]]) -> Result<Self, HomographyError> {
        let n = from.len().min(to.len());
        if n < 4 {
            return Err(HomographyError::TooFew(n));
        }
        for (i, (a, b)) in from.iter().zip(to).enumerate() {
            for (what, v) in [("image point", a), ("table point", b)] {
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(HomographyError::NotFinite { index: i, what, value: *v });
                }
            }
        }
        let (ta, tb) = (normaliser(&from[..n]), normaliser(&to[..n]));
        let mut ata = SMatrix::<f64, 9, 9>::zeros();
        for (a, b) in from.iter().zip(to).take(n) {
            let p = apply(&ta, *a);
            let q = apply(&tb, *b);
            let (x, y) = (q.x / q.z, q.y / q.z);
            let r1 = SMatrix::<f64, 1, 9>::from_row_slice(&[-p.x, -p.y, -1.0, 0.0, 0.0, 0.0, x * p.x, x * p.y, x]);
            let r2 = SMatrix::<f64, 1, 9>::from_row_slice(&[0.0, 0.0, 0.0, -p.x, -p.y, -1.0, y * p.x, y * p.y, y]);
            ata += r1.transpose() * r1 + r2.transpose() * r2;
        }
        let eig = SymmetricEigen::new(ata);
        let mut order: Vec<usize> = (0..9).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        let (l0, l1, lmax) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]], eig.eigenvalues[order[8]]);
        // A unique solution needs a one-dimensional null space: the second smallest eigenvalue
        // clearly above zero (and above the smallest: least squares leaves a residual).
        if !(l1 > 1e-9 * lmax && l1 > 10.0 * l0.max(0.0)) {
            return Err(HomographyError::Degenerate(n));
        }
        let v = eig.eigenvectors.column(order[0]);
        let hn = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
        let Some(tb_inv) = tb.try_inverse() else { return Err(HomographyError::Degenerate(n)) };
        let h = tb_inv * hn * ta;
        if h.determinant().abs() < 1e-15 * h.norm().powi(3) {
            return Err(HomographyError::Degenerate(n));
        }
        Ok(Self::from_matrix(h))
    }

    /// The matrix.
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.h
    }

    /// The image of `p` (`None` on the line at infinity).
    pub fn map(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let q = apply(&self.h, p);
        (q.z.abs() > 1e-12).then(|| [q.x / q.z, q.y / q.z])
    }

    /// The preimage of `q` (table → image).
    pub fn unmap(&self, q: [f64; 2]) -> Option<[f64; 2]> {
        let p = apply(&self.inv, q);
        (p.z.abs() > 1e-12).then(|| [p.x / p.z, p.y / p.z])
    }

    /// The image of `p` and the area a unit square there covers after the map (|det J|):
    /// one pixel's area on the table.
    pub fn map_with_area(&self, p: [f64; 2]) -> Option<([f64; 2], f64)> {
        let h = &self.h;
        let w = h[(2, 0)] * p[0] + h[(2, 1)] * p[1] + h[(2, 2)];
        if w.abs() <= 1e-12 {
            return None;
        }
        let x = (h[(0, 0)] * p[0] + h[(0, 1)] * p[1] + h[(0, 2)]) / w;
        let y = (h[(1, 0)] * p[0] + h[(1, 1)] * p[1] + h[(1, 2)]) / w;
        let j00 = (h[(0, 0)] - x * h[(2, 0)]) / w;
        let j01 = (h[(0, 1)] - x * h[(2, 1)]) / w;
        let j10 = (h[(1, 0)] - y * h[(2, 0)]) / w;
        let j11 = (h[(1, 1)] - y * h[(2, 1)]) / w;
        Some(([x, y], (j00 * j11 - j01 * j10).abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn truth() -> Homography {
        Homography::from_matrix(Matrix3::new(0.002, 0.0003, -0.4, -0.0001, 0.0021, -0.3, 0.00002, -0.00001, 1.0))
    }

    #[test]
    fn four_pairs_recover_the_map() {
        let h = truth();
        let img = [[10.0, 20.0], [600.0, 30.0], [620.0, 450.0], [15.0, 470.0]];
        let tab: Vec<[f64; 2]> = img.iter().map(|p| h.map(*p).expect("finite")).collect();
        let fit = Homography::fit(&img, &tab).expect("fit");
        for p in [[320.0, 240.0], [100.0, 400.0], [500.0, 80.0]] {
            let (a, b) = (h.map(p).expect("a"), fit.map(p).expect("b"));
            assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9, "{a:?} {b:?}");
            let back = fit.unmap(b).expect("back");
            assert!((back[0] - p[0]).abs() < 1e-6 && (back[1] - p[1]).abs() < 1e-6);
        }
    }

    #[test]
    fn collinear_and_too_few_are_refused() {
        let line = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]];
        assert_eq!(Homography::fit(&line, &line), Err(HomographyError::Degenerate(5)));
        assert_eq!(Homography::fit(&line[..3], &line[..3]), Err(HomographyError::TooFew(3)));
        let mut bad = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        bad[2][1] = f64::NAN;
        assert!(matches!(Homography::fit(&bad, &bad), Err(HomographyError::NotFinite { index: 2, .. })));
    }

    #[test]
    fn area_is_the_jacobian_determinant() {
        let h = truth();
        let p = [300.0, 200.0];
        let (_, area) = h.map_with_area(p).expect("finite");
        let e = 1e-3;
        let m = |q: [f64; 2]| h.map(q).expect("finite");
        let (a, b, c) = (m(p), m([p[0] + e, p[1]]), m([p[0], p[1] + e]));
        let fd = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs() / (e * e);
        assert!((fd - area).abs() < 1e-4 * area, "{fd} vs {area}");
    }

    proptest! {
        #[test]
        fn noisy_overdetermined_fit_stays_close(noise in 0.0f64..0.3, seed in 0u64..1000) {
            let h = truth();
            let mut r = crate::SplitMix64::new(seed);
            let img: Vec<[f64; 2]> = (0..12).map(|i| [40.0 + 50.0 * (i % 4) as f64 * 3.5, 40.0 + 130.0 * (i / 4) as f64]).collect();
            let noisy: Vec<[f64; 2]> = img.iter().map(|p| [p[0] + noise * r.normal(), p[1] + noise * r.normal()]).collect();
            let tab: Vec<[f64; 2]> = img.iter().map(|p| h.map(*p).expect("finite")).collect();
            let fit = Homography::fit(&noisy, &tab).expect("fit");
            let (a, b) = (h.map([320.0, 240.0]).expect("a"), fit.map([320.0, 240.0]).expect("b"));
            // 0.3 px of noise is below a millimetre on this table.
            prop_assert!(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < 1e-3);
        }
    }
}
