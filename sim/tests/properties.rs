//! Property tests of the kinematics and dynamics: finite differences, symmetry, the
//! identities of eqs. (36)–(37), and energy conservation of the simulated LWR.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use nalgebra::{DMatrix, Matrix3, Matrix6xX, RowDVector, Vector3};
use proptest::prelude::*;
use sim::dynamics::{Gravity, TaskSpace};
use sim::integrator::{ArmState, Integrator, Method};
use sim::kinematics::reduced_jacobian;
use sim::{ArmData, ArmModel, Pose};

fn arms() -> Vec<ArmModel> {
    vec![
        sim::robots::lab_arm(),
        sim::robots::lwr("lwr", Pose::IDENTITY),
        sim::robots::lwr("tilted", Pose { r: Pose::rotation_rpy(0.3, -0.2, 1.0), p: Vector3::new(0.5, -0.4, 0.2) }),
    ]
}

fn config(arm: &ArmModel, u: &[f64]) -> Vec<f64> {
    arm.joints.iter().zip(u).map(|(j, s)| j.limits.q_min_rad + (j.limits.q_max_rad - j.limits.q_min_rad) * s).collect()
}

/// Rotation vector of a small rotation R: the axial vector of (R − Rᵀ)/2, exact to O(θ³)
/// and free of the acos cancellation of the general log map.
fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5
}

fn point_on(arm: &ArmModel, data: &ArmData, link: usize, local: &Vector3<f64>) -> Vector3<f64> {
    let _ = arm;
    data.link_pose[link].transform_point(local)
}

const EPS: f64 = 1e-6;

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// J_o of a point fixed on a link equals the central finite difference of its position
    /// (linear rows) and of the link rotation (angular rows).
    #[test]
    fn point_jacobian_matches_finite_differences(u in prop::collection::vec(0.0..1.0f64, 7), link_u in 0.0..1.0f64, px in -0.2..0.2f64, py in -0.2..0.2f64, pz in -0.2..0.2f64) {
        for arm in arms() {
            let n = arm.dof();
            let q = config(&arm, &u[..n]);
            let link = ((link_u * n as f64) as usize).min(n - 1);
            let local = Vector3::new(px, py, pz);
            let mut d = ArmData::new(&arm);
            arm.forward_kinematics(&mut d, &q);
            let p = point_on(&arm, &d, link, &local);
            let mut j = Matrix6xX::zeros(n);
            arm.point_jacobian(&d, link, &p, &mut j);
            let r0 = d.link_pose[link].r;
            for c in 0..n {
                let mut qp = q.clone(); qp[c] += EPS;
                let mut qm = q.clone(); qm[c] -= EPS;
                arm.forward_kinematics(&mut d, &qp);
                let (pp, rp) = (point_on(&arm, &d, link, &local), d.link_pose[link].r);
                arm.forward_kinematics(&mut d, &qm);
                let (pm, rm) = (point_on(&arm, &d, link, &local), d.link_pose[link].r);
                let lin = (pp - pm) / (2.0 * EPS);
                let ang = (log_so3(&(rp * r0.transpose())) - log_so3(&(rm * r0.transpose()))) / (2.0 * EPS);
                for r in 0..3 {
                    prop_assert!((j[(r, c)] - lin[r]).abs() < 1e-8, "{} lin col {c}: {} vs {}", arm.name, j[(r, c)], lin[r]);
                    prop_assert!((j[(r + 3, c)] - ang[r]).abs() < 1e-8, "{} ang col {c}: {} vs {} (q {:?})", arm.name, j[(r + 3, c)], ang[r], q);
                }
            }
            // The reduced 1-D Jacobian (15) is the projection on n_o.
            let n_o = Vector3::new(0.3, -0.5, 0.8).normalize();
            let mut jd = RowDVector::zeros(n);
            reduced_jacobian(&n_o, &j, &mut jd);
            let qd: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let v = j.fixed_rows::<3>(0) * nalgebra::DVector::from_column_slice(&qd);
            prop_assert!(((&jd * nalgebra::DVector::from_column_slice(&qd))[0] - n_o.dot(&v)).abs() < 1e-12);
            // And so is the matrix-free projection, zero past the link.
            let mut along = vec![0.0; n];
            arm.point_jacobian_along(&d, link, &p, &n_o, |c, x| along[c] = x);
            for c in 0..n {
                prop_assert!((along[c] - jd[c]).abs() < 1e-12, "{} col {c}: {} vs {}", arm.name, along[c], jd[c]);
            }
        }
    }

    /// H is symmetric positive definite, τ = H q̈ + h + g, and forward dynamics inverts RNEA.
    #[test]
    fn mass_matrix_spd_and_dynamics_consistent(u in prop::collection::vec(0.0..1.0f64, 7), w in prop::collection::vec(-2.0..2.0f64, 14)) {
        for arm in arms() {
            let n = arm.dof();
            let q = config(&arm, &u[..n]);
            let (qd, qdd) = (&w[..n], &w[7..7 + n]);
            let mut d = ArmData::new(&arm);
            arm.forward_kinematics(&mut d, &q);
            arm.update_inertias(&mut d);
            arm.crba(&mut d);
            let h = d.mass_matrix.clone();
            prop_assert!((&h - h.transpose()).abs().max() < 1e-14);
            let eig = h.clone().symmetric_eigenvalues();
            prop_assert!(eig.min() > 0.0, "{}: H eigenvalues {eig}", arm.name);
            arm.rnea(&mut d, qd, qdd, Gravity::On, None);
            let tau = d.tau.clone();
            arm.rnea(&mut d, qd, &vec![0.0; n], Gravity::On, None);
            let bias = d.tau.clone();
            let lhs = &h * nalgebra::DVector::from_column_slice(qdd) + &bias;
            prop_assert!((&lhs - &tau).abs().max() < 1e-10);
            arm.forward_dynamics(&mut d, &q, qd, tau.as_slice(), None).unwrap();
            for i in 0..n {
                prop_assert!((d.qdd[i] - qdd[i]).abs() < 1e-8, "{}: qdd[{i}] {} vs {}", arm.name, d.qdd[i], qdd[i]);
            }
        }
    }

    /// J J̄ = I, N̄ idempotent, J N̄ = 0, N̄ H⁻¹ = H⁻¹ N̄ᵀ (used for eq. (43)); and
    /// J̇, Ḣ, N̄̇ match central finite differences along q(t) = q + t q̇.
    #[test]
    fn dynamically_consistent_inverse_identities(u in prop::collection::vec(0.05..0.95f64, 7), w in prop::collection::vec(-1.5..1.5f64, 7), rows in 0usize..3) {
        let row_sets: [&[usize]; 3] = [&[0, 1, 2], &[0, 1, 2, 3, 4, 5], &[0, 1]];
        for arm in arms() {
            let n = arm.dof();
            let sel = if n == 4 { &[0usize, 1][..] } else { row_sets[rows] };
            let m = sel.len();
            let q = config(&arm, &u[..n]);
            let qd = &w[..n];
            let mut d = ArmData::new(&arm);
            let mut ts = TaskSpace::new(m, n);
            let mut jac = Matrix6xX::zeros(n);
            let mut jdot = Matrix6xX::zeros(n);
            let eval = |q: &[f64], d: &mut ArmData, ts: &mut TaskSpace, jac: &mut Matrix6xX<f64>, jdot: &mut Matrix6xX<f64>| -> bool {
                arm.forward_kinematics(d, q);
                arm.forward_velocity(d, qd);
                arm.update_inertias(d);
                arm.crba(d);
                arm.factor_mass_matrix(d).unwrap();
                arm.mass_matrix_dot(d);
                arm.ee_jacobian(d, jac);
                let p = d.ee_pose.p;
                arm.point_jacobian_dot(d, n - 1, &p, jdot);
                ts.set_jacobian_rows(jac, sel);
                ts.set_jacobian_dot_rows(jdot, sel);
                if ts.dynamically_consistent_inverse(d).is_err() { return false; }
                ts.projector_dot(d);
                true
            };
            if !eval(&q, &mut d, &mut ts, &mut jac, &mut jdot) { continue; }
            // Skip near-singular task Jacobians, where finite differences are meaningless.
            let sv = ts.jac.clone().svd(false, false).singular_values;
            if sv.min() < 0.05 { continue; }
            let eye_m = DMatrix::<f64>::identity(m, m);
            prop_assert!((&ts.jac * &ts.jbar - &eye_m).abs().max() < 1e-9, "{}: J J̄ ≠ I", arm.name);
            prop_assert!((&ts.nbar * &ts.nbar - &ts.nbar).abs().max() < 1e-9, "{}: N̄ not idempotent", arm.name);
            prop_assert!((&ts.jac * &ts.nbar).abs().max() < 1e-9);
            let hinv = d.mass_matrix.clone().try_inverse().unwrap();
            prop_assert!((&ts.nbar * &hinv - &hinv * ts.nbar.transpose()).abs().max() < 1e-9);
            // J̇q̇ from the bias accelerations equals J̇ · q̇.
            let p = d.ee_pose.p;
            let (lin, ang) = arm.point_jdot_qd(&d, n - 1, &p);
            let jq = &jdot * nalgebra::DVector::from_column_slice(qd);
            prop_assert!((Vector3::new(jq[0], jq[1], jq[2]) - lin).norm() < 1e-10);
            prop_assert!((Vector3::new(jq[3], jq[4], jq[5]) - ang).norm() < 1e-10);
            // The matrix-free products the controller uses equal the formed matrices times a
            // vector: Ḣ z, N̄ v, N̄ᵀ v and N̄̇ v, for v = q̇ and a vector unrelated to it.
            for v in [qd.to_vec(), (0..n).map(|i| 0.3 - 0.2 * i as f64 + u[i % u.len()]).collect::<Vec<f64>>()] {
                let vv = nalgebra::DVector::from_column_slice(&v);
                let mut got = vec![0.0; n];
                arm.mass_matrix_dot_times(&d, &v, &mut got);
                let want = &d.mass_matrix_dot * &vv;
                let scale = want.abs().max().max(1.0);
                prop_assert!((nalgebra::DVector::from_column_slice(&got) - &want).abs().max() < 1e-12 * scale, "{}: Ḣ z", arm.name);
                for (what, want) in [("N̄ v", &ts.nbar * &vv), ("N̄ᵀ v", ts.nbar.transpose() * &vv), ("N̄̇ v", &ts.nbar_dot * &vv)] {
                    match what {
                        "N̄ v" => ts.projector_times(&v, &mut got),
                        "N̄ᵀ v" => ts.projector_transpose_times(&v, &mut got),
                        _ => ts.projector_dot_times(&arm, &d, &v, &mut got),
                    }
                    let err = (nalgebra::DVector::from_column_slice(&got) - &want).abs().max();
                    prop_assert!(err < 1e-9 * want.abs().max().max(1.0), "{}: {what} off by {err}", arm.name);
                }
            }
            let (j0, hd0, nd0, jd0) = (ts.jac.clone(), d.mass_matrix_dot.clone(), ts.nbar_dot.clone(), ts.jac_dot.clone());
            let step = |s: f64| -> Vec<f64> { q.iter().zip(qd).map(|(a, b)| a + s * b).collect() };
            let mut dd = ArmData::new(&arm);
            let mut tp = TaskSpace::new(m, n);
            let mut tm = TaskSpace::new(m, n);
            prop_assert!(eval(&step(EPS), &mut dd, &mut tp, &mut jac, &mut jdot));
            let hp = dd.mass_matrix.clone();
            prop_assert!(eval(&step(-EPS), &mut dd, &mut tm, &mut jac, &mut jdot));
            let hm = dd.mass_matrix.clone();
            let fd_h = (hp - hm) / (2.0 * EPS);
            let fd_j = (&tp.jac - &tm.jac) / (2.0 * EPS);
            let fd_n = (&tp.nbar - &tm.nbar) / (2.0 * EPS);
            let scale = |x: &DMatrix<f64>| x.abs().max().max(1.0);
            prop_assert!((&fd_h - &hd0).abs().max() < 1e-6 * scale(&hd0), "{}: Ḣ vs FD {}", arm.name, (&fd_h - &hd0).abs().max());
            prop_assert!((&fd_j - &jd0).abs().max() < 1e-6 * scale(&jd0), "{}: J̇ vs FD", arm.name);
            prop_assert!((&fd_n - &nd0).abs().max() < 1e-5 * scale(&nd0), "{}: N̄̇ vs FD {}", arm.name, (&fd_n - &nd0).abs().max());
            let _ = j0;
        }
    }
}

/// The unforced, undamped LWR conserves its total energy within 0.1 % over 10 s.
#[test]
fn lwr_energy_is_conserved() {
    let arm = sim::robots::lwr("lwr", Pose::IDENTITY);
    let n = arm.dof();
    let mut d = ArmData::new(&arm);
    let mut state = ArmState::zeros(n);
    state.q.copy_from_slice(&[0.3, 0.8, -0.4, -1.1, 0.5, 0.9, 0.0]);
    state.qd.copy_from_slice(&[0.5, -0.3, 0.8, 0.2, -0.6, 0.4, 1.0]);
    let energy = |d: &mut ArmData, s: &ArmState| {
        arm.forward_kinematics(d, s.q.as_slice());
        arm.forward_velocity(d, s.qd.as_slice());
        arm.update_inertias(d);
        arm.energy(d)
    };
    let e0 = energy(&mut d, &state);
    let mut integ = Integrator::new(Method::Rk4, n);
    let tau = vec![0.0; n];
    let dt_s = 1e-3;
    let mut worst: f64 = 0.0;
    let mut max_speed: f64 = 0.0;
    for _ in 0..10_000 {
        integ.step(&arm, &mut d, &mut state, &tau, None, dt_s).expect("H positive definite");
        let e = energy(&mut d, &state);
        worst = worst.max((e - e0).abs());
        max_speed = max_speed.max(state.qd.amax());
    }
    // The arm must actually swing (falls under gravity), or the test would prove nothing.
    assert!(max_speed > 2.0, "arm barely moved: max |qd| = {max_speed}");
    let rel = worst / e0.abs();
    eprintln!(
        "LWR energy: E0 = {e0:.6} J, worst drift {worst:.3e} J ({:.2e} relative), max |qd| {max_speed:.2} rad/s",
        rel
    );
    assert!(rel < 1e-3, "energy drift {rel:.3e} relative exceeds 0.1 %");
}
