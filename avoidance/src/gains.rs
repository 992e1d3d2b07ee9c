//! The activation gains of the paper, as pure functions of distance or time.

/// Obstacle-avoidance gain α_v of eq. (18) (also α_f of eq. (61)):
/// `(d_m / d)² − 1` below the critical distance `d_m`, else 0. `order` generalises the
/// exponent 2 ("a higher order in (18)", section 4.4). Zero at `d = d_m`, so the avoiding
/// velocity or force switches on smoothly. `d ≤ 0` (contact) is treated as a tiny
/// positive distance, giving a large but finite gain.
pub fn alpha_v(d_m: f64, d_crit_m: f64, order: i32) -> f64 {
    if d_m >= d_crit_m {
        return 0.0;
    }
    let d = d_m.max(1e-4 * d_crit_m);
    (d_crit_m / d).powi(order) - 1.0
}

/// Homogeneous-term gain α_h of eq. (20): 1 inside `d_m`, a half-cosine blend to 0 at the
/// influence distance `d_i`, 0 beyond.
///
/// The text prints the blend as `½(1 − cos(π (d − d_m)/(d_i − d_m)))`, which is 0 at `d_m`
/// and 1 at `d_i`: it would jump at both ends, against the paper's own Fig. 3 and its aim
/// of smooth transitions. The continuous blend is `½(1 + cos(…))`, used here.
pub fn alpha_h(d_m: f64, d_crit_m: f64, d_infl_m: f64) -> f64 {
    if d_m <= d_crit_m {
        1.0
    } else if d_m < d_infl_m {
        0.5 * (1.0 + (std::f64::consts::PI * (d_m - d_crit_m) / (d_infl_m - d_crit_m)).cos())
    } else {
        0.0
    }
}

/// Weights of eq. (22): `w_i = (d_i − d_o,i) / Σ_k (d_i − d_o,k)` over the active
/// obstacles, written into `out`. All weights are zero when no obstacle is inside `d_i`.
pub fn weights(distances_m: &[f64], d_infl_m: f64, out: &mut [f64]) {
    let total: f64 = distances_m.iter().map(|d| (d_infl_m - d).max(0.0)).sum();
    for (w, d) in out.iter_mut().zip(distances_m) {
        *w = if total > 0.0 { (d_infl_m - d).max(0.0) / total } else { 0.0 };
    }
}

/// Priority activation λ of eq. (33): 1 inside `d_m`, `(d_m / d)ⁿ` outside.
pub fn lambda(d_m: f64, d_crit_m: f64, order: i32) -> f64 {
    if d_m < d_crit_m { 1.0 } else { (d_crit_m / d_m).powi(order) }
}

/// Tactile gain α_t of eq. (50) for a contact that started at `t_s` and (if it ended)
/// ended at `t_e`: `e^{T_i (t − t_s)}` during contact, then decaying with `e^{−T_d (t − t_e)}`,
/// capped at `cap`.
pub fn alpha_t(t: f64, t_start: Option<f64>, t_end: Option<f64>, t_i: f64, t_d: f64, cap: f64) -> f64 {
    let Some(ts) = t_start else { return 0.0 };
    if t < ts {
        return 0.0;
    }
    let v = match t_end {
        Some(te) if t >= te => (t_i * (te - ts)).exp() * (-t_d * (t - te)).exp(),
        _ => (t_i * (t - ts)).exp(),
    };
    v.min(cap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_v_is_zero_at_and_beyond_dm() {
        assert_eq!(alpha_v(0.2, 0.2, 2), 0.0);
        assert_eq!(alpha_v(0.3, 0.2, 2), 0.0);
        assert!((alpha_v(0.1, 0.2, 2) - 3.0).abs() < 1e-15);
        assert!(alpha_v(0.0, 0.2, 2).is_finite());
        // Continuity just inside d_m.
        assert!(alpha_v(0.2 - 1e-9, 0.2, 2) < 1e-7);
    }

    #[test]
    fn alpha_h_blends_continuously() {
        assert_eq!(alpha_h(0.1, 0.2, 0.3), 1.0);
        assert!((alpha_h(0.25, 0.2, 0.3) - 0.5).abs() < 1e-12);
        assert_eq!(alpha_h(0.3, 0.2, 0.3), 0.0);
        assert!((alpha_h(0.2 + 1e-9, 0.2, 0.3) - 1.0).abs() < 1e-6);
        assert!(alpha_h(0.3 - 1e-9, 0.2, 0.3) < 1e-6);
    }

    #[test]
    fn weights_sum_to_one_and_favour_the_nearest() {
        let mut w = [0.0; 3];
        weights(&[0.05, 0.2, 0.4], 0.3, &mut w);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(w[0] > w[1] && w[2] == 0.0);
    }

    #[test]
    fn lambda_and_alpha_t_shapes() {
        assert_eq!(lambda(0.1, 0.2, 2), 1.0);
        assert!((lambda(0.4, 0.2, 2) - 0.25).abs() < 1e-15);
        assert_eq!(alpha_t(1.0, None, None, 6.0, 8.0, 100.0), 0.0);
        assert!((alpha_t(1.0, Some(1.0), None, 6.0, 8.0, 100.0) - 1.0).abs() < 1e-15);
        let peak = alpha_t(1.1, Some(1.0), Some(1.1), 6.0, 8.0, 100.0);
        assert!((peak - (0.6f64).exp()).abs() < 1e-12);
        assert!(alpha_t(1.3, Some(1.0), Some(1.1), 6.0, 8.0, 100.0) < peak);
        assert_eq!(alpha_t(5.0, Some(1.0), None, 6.0, 8.0, 20.0), 20.0);
    }
}
