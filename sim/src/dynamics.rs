//! Rigid-body dynamics of one arm: eq. (3) of the paper, `τ = H q̈ + h + g − τ_F`.
//!
//! * [`ArmModel::crba`]: the joint-space inertia `H` by the composite-rigid-body algorithm;
//! * [`ArmModel::rnea`]: inverse dynamics by recursive Newton–Euler (gives `h`, `g`, and
//!   `τ` for any `q̈` and external link forces);
//! * [`ArmModel::forward_dynamics`]: `q̈ = H⁻¹(τ + τ_F − h − g)` for the simulator;
//! * [`ArmModel::mass_matrix_dot`]: `Ḣ`, needed by the derivative of the projector;
//! * [`TaskSpace`]: the dynamically consistent inverse `J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹` of eq. (36),
//!   the null-space projector `N̄ = I − J̄J` and its time derivative `N̄̇` (both in eq. (37)).
//!
//! All recursions run in world coordinates on spatial vectors ([`crate::spatial`]).

use nalgebra::{DMatrix, DVector, Matrix6xX};

use crate::kinematics::ArmData;
use crate::linalg::{NotPositiveDefinite, cholesky_in_place, cholesky_solve_in_place};
use crate::model::ArmModel;
use crate::spatial::{Force, Motion};

/// Whether inverse dynamics includes gravity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gravity {
    /// Include the model's gravity.
    On,
    /// Leave gravity out.
    Off,
}

impl ArmModel {
    /// Joint-space inertia matrix `H` into `data.mass_matrix` (full, symmetric).
    /// Needs [`ArmModel::forward_kinematics`] and [`ArmModel::update_inertias`].
    pub fn crba(&self, data: &mut ArmData) {
        let n = self.dof();
        let mut acc = crate::spatial::SpatialInertia::default();
        for i in (0..n).rev() {
            acc = acc.add(&data.body_inertia[i]);
            data.composite[i] = acc;
            let f = acc.apply(&data.axis[i]);
            for j in 0..=i {
                let hij = data.axis[j].dot(&f);
                data.mass_matrix[(i, j)] = hij;
                data.mass_matrix[(j, i)] = hij;
            }
        }
    }

    /// Recursive Newton–Euler inverse dynamics into `data.tau`:
    /// `τ = H q̈ + h(q, q̇) + g(q) − Σ J_kᵀ F_k`, with `f_ext[k]` the spatial force (world,
    /// moment about the world origin) acting on link `k`.
    /// Needs [`ArmModel::forward_kinematics`] and [`ArmModel::update_inertias`].
    pub fn rnea(&self, data: &mut ArmData, qd: &[f64], qdd: &[f64], gravity: Gravity, f_ext: Option<&[Force]>) {
        let n = self.dof();
        assert!(qd.len() == n && qdd.len() == n, "rnea input lengths");
        let mut v = Motion::ZERO;
        let mut a = match gravity {
            Gravity::On => Motion { w: nalgebra::Vector3::zeros(), v: -self.gravity_m_s2 },
            Gravity::Off => Motion::ZERO,
        };
        for i in 0..n {
            let s = data.axis[i];
            let sq = s.scale(qd[i]);
            v = v.add(&sq);
            a = a.add(&s.scale(qdd[i])).add(&v.cross_motion(&sq));
            let inertia = &data.body_inertia[i];
            let mut f = inertia.apply(&a).add(&v.cross_force(&inertia.apply(&v)));
            if let Some(fx) = f_ext {
                f.n -= fx[i].n;
                f.f -= fx[i].f;
            }
            data.rnea_acc[i] = a;
            data.rnea_force[i] = f;
        }
        for i in (0..n).rev() {
            let f = data.rnea_force[i];
            data.tau[i] = data.axis[i].dot(&f);
            if i > 0 {
                data.rnea_force[i - 1] = data.rnea_force[i - 1].add(&f);
            }
        }
    }

    /// Gravity torques `g(q)` into `data.tau`.
    pub fn gravity_torques(&self, data: &mut ArmData) {
        let n = self.dof();
        let zeros = [0.0; crate::model::MAX_DOF];
        self.rnea(data, &zeros[..n], &zeros[..n], Gravity::On, None);
    }

    /// Coriolis and centrifugal torques `h(q, q̇)` into `data.tau` (no gravity).
    pub fn coriolis_torques(&self, data: &mut ArmData, qd: &[f64]) {
        let zeros = [0.0; crate::model::MAX_DOF];
        self.rnea(data, qd, &zeros[..self.dof()], Gravity::Off, None);
    }

    /// Cholesky-factor `H` into `data.mass_chol`. Needs [`ArmModel::crba`].
    pub fn factor_mass_matrix(&self, data: &mut ArmData) -> Result<(), NotPositiveDefinite> {
        cholesky_in_place(&data.mass_matrix, &mut data.mass_chol, self.dof())
    }

    /// Forward dynamics: the full pipeline (kinematics, `H`, `h + g`) for state `(q, q̇)`,
    /// joint torques `tau` and optional external link forces; `q̈` lands in `data.qdd`.
    pub fn forward_dynamics(
        &self,
        data: &mut ArmData,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        f_ext: Option<&[Force]>,
    ) -> Result<(), NotPositiveDefinite> {
        let n = self.dof();
        assert_eq!(tau.len(), n, "torque length");
        self.forward_kinematics(data, q);
        self.update_inertias(data);
        self.crba(data);
        self.factor_mass_matrix(data)?;
        let zeros = [0.0; crate::model::MAX_DOF];
        self.rnea(data, qd, &zeros[..n], Gravity::On, f_ext);
        for i in 0..n {
            data.qdd[i] = tau[i] - data.tau[i];
        }
        cholesky_solve_in_place(&data.mass_chol, n, &mut data.qdd);
        Ok(())
    }

    /// `Ḣ(q, q̇)` into `data.mass_matrix_dot`. Needs [`ArmModel::forward_kinematics`],
    /// [`ArmModel::forward_velocity`], [`ArmModel::update_inertias`] and [`ArmModel::crba`].
    ///
    /// With `H_ij = S_jᵀ I^c_i S_i` (i ≥ j) and `Ṡ_k = v_k ×ₘ S_k`,
    /// `Ḣ_ij = Ṡ_jᵀ I^c_i S_i + S_jᵀ (İ^c_i S_i + I^c_i Ṡ_i)`, `İ^c_i = Σ_{k ≥ i} İ_k`.
    pub fn mass_matrix_dot(&self, data: &mut ArmData) {
        let n = self.dof();
        let mut acc = nalgebra::Matrix6::zeros();
        for i in (0..n).rev() {
            acc += data.body_inertia[i].derivative_matrix(&data.velocity[i]);
            data.composite_dot[i] = acc;
        }
        for i in 0..n {
            let s_i = data.axis[i];
            let sd_i = data.velocity[i].cross_motion(&s_i);
            let f = data.composite[i].apply(&s_i);
            let fd_a = data.composite_dot[i] * s_i.to_vec6();
            let fd_b = data.composite[i].apply(&sd_i);
            let fd = Force::from_vec6(&fd_a).add(&fd_b);
            for j in 0..=i {
                let s_j = data.axis[j];
                let sd_j = data.velocity[j].cross_motion(&s_j);
                let v = sd_j.dot(&f) + s_j.dot(&fd);
                data.mass_matrix_dot[(i, j)] = v;
                data.mass_matrix_dot[(j, i)] = v;
            }
        }
    }

    /// `Ḣ z` into `out` (first `n` entries) without forming `Ḣ`: the time derivative, along
    /// the joint velocities of the last [`ArmModel::forward_velocity`], of `H z` computed as
    /// inverse dynamics at rest with `q̈ = z`,
    /// `(H z)_i = S_iᵀ Σ_{k ≥ i} I_k a_k`, `a_k = Σ_{j ≤ k} S_j z_j`; differentiated with
    /// `Ṡ_j = v_j ×ₘ S_j` and `İ_k a = v_k ×* (I_k a) − I_k (v_k ×ₘ a)`. O(n) spatial-vector
    /// operations, where [`ArmModel::mass_matrix_dot`] forms the n×n `Ḣ` from 6×6 products;
    /// the controller needs `Ḣ` only times one vector ([`TaskSpace::projector_dot_times`]).
    /// Needs [`ArmModel::forward_kinematics`], [`ArmModel::forward_velocity`] and
    /// [`ArmModel::update_inertias`].
    pub fn mass_matrix_dot_times(&self, data: &ArmData, z: &[f64], out: &mut [f64]) {
        let n = self.dof();
        assert!(z.len() >= n && out.len() >= n, "mass_matrix_dot_times lengths");
        let mut f = [Force::ZERO; crate::model::MAX_DOF];
        let mut fd = [Force::ZERO; crate::model::MAX_DOF];
        let (mut a, mut ad) = (Motion::ZERO, Motion::ZERO);
        for k in 0..n {
            let (s, v) = (data.axis[k], data.velocity[k]);
            a = a.add(&s.scale(z[k]));
            ad = ad.add(&v.cross_motion(&s).scale(z[k]));
            let inertia = &data.body_inertia[k];
            let ia = inertia.apply(&a);
            f[k] = ia;
            fd[k] = v.cross_force(&ia).add(&inertia.apply(&ad.sub(&v.cross_motion(&a))));
        }
        let (mut total, mut total_d) = (Force::ZERO, Force::ZERO);
        for i in (0..n).rev() {
            total = total.add(&f[i]);
            total_d = total_d.add(&fd[i]);
            let s = data.axis[i];
            out[i] = data.velocity[i].cross_motion(&s).dot(&total) + s.dot(&total_d);
        }
    }

    /// Total mechanical energy (kinetic + potential, J) at the state of the last
    /// [`ArmModel::forward_velocity`] and [`ArmModel::update_inertias`]. Potential energy is
    /// `−m gᵀ c` summed over links (zero at the world origin).
    pub fn energy(&self, data: &ArmData) -> f64 {
        let mut e = 0.0;
        for i in 0..self.dof() {
            let b = &data.body_inertia[i];
            e += b.kinetic_energy(&data.velocity[i]) - self.gravity_m_s2.dot(&b.h);
        }
        e
    }
}

/// Buffers and results for an `m`-dimensional task of an `n`-joint arm: `J̄` (36),
/// `N̄ = I − J̄J` and `N̄̇` (37).
#[derive(Debug, Clone)]
pub struct TaskSpace {
    /// Task dimension.
    pub m: usize,
    /// Joint count.
    pub n: usize,
    /// Task Jacobian `J` (m×n), set by the caller.
    pub jac: DMatrix<f64>,
    /// Its derivative `J̇` (m×n), set by the caller before [`TaskSpace::projector_dot`].
    pub jac_dot: DMatrix<f64>,
    /// `J̄` (n×m).
    pub jbar: DMatrix<f64>,
    /// `N̄` (n×n).
    pub nbar: DMatrix<f64>,
    /// `N̄̇` (n×n).
    pub nbar_dot: DMatrix<f64>,
    /// `Λ = (J H⁻¹ Jᵀ)⁻¹` (m×m), the task-space inertia.
    pub lambda: DMatrix<f64>,
    x: DMatrix<f64>,
    xdot: DMatrix<f64>,
    a: DMatrix<f64>,
    a_chol: DMatrix<f64>,
    lambda_dot: DMatrix<f64>,
    jbar_dot: DMatrix<f64>,
    tmp_mm: DMatrix<f64>,
    tmp_nm: DMatrix<f64>,
    vec_n: DVector<f64>,
    vec_n2: DVector<f64>,
}

/// The task Jacobian has lost rank: `J H⁻¹ Jᵀ` is singular.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TaskSpaceError {
    /// `H` is not positive definite.
    #[error("mass matrix: {0}")]
    MassMatrix(NotPositiveDefinite),
    /// `J H⁻¹ Jᵀ` is not positive definite (the task Jacobian is singular).
    #[error("task Jacobian is singular: J H⁻¹ Jᵀ {0}")]
    Singular(NotPositiveDefinite),
}

impl TaskSpace {
    /// Buffers for an `m`-dimensional task on an `n`-joint arm.
    pub fn new(m: usize, n: usize) -> Self {
        Self {
            m,
            n,
            jac: DMatrix::zeros(m, n),
            jac_dot: DMatrix::zeros(m, n),
            jbar: DMatrix::zeros(n, m),
            nbar: DMatrix::zeros(n, n),
            nbar_dot: DMatrix::zeros(n, n),
            lambda: DMatrix::zeros(m, m),
            x: DMatrix::zeros(n, m),
            xdot: DMatrix::zeros(n, m),
            a: DMatrix::zeros(m, m),
            a_chol: DMatrix::zeros(m, m),
            lambda_dot: DMatrix::zeros(m, m),
            jbar_dot: DMatrix::zeros(n, m),
            tmp_mm: DMatrix::zeros(m, m),
            tmp_nm: DMatrix::zeros(n, m),
            vec_n: DVector::zeros(n),
            vec_n2: DVector::zeros(n),
        }
    }

    /// Copy rows `rows` of a 6×n Jacobian into `jac` (e.g. `[0, 1]` for planar x–y).
    pub fn set_jacobian_rows(&mut self, full: &Matrix6xX<f64>, rows: &[usize]) {
        for (r, &src) in rows.iter().enumerate() {
            for c in 0..self.n {
                self.jac[(r, c)] = full[(src, c)];
            }
        }
    }

    /// Copy rows `rows` of a 6×n `J̇` into `jac_dot`.
    pub fn set_jacobian_dot_rows(&mut self, full: &Matrix6xX<f64>, rows: &[usize]) {
        for (r, &src) in rows.iter().enumerate() {
            for c in 0..self.n {
                self.jac_dot[(r, c)] = full[(src, c)];
            }
        }
    }

    /// `J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹` (eq. (36)) and `N̄ = I − J̄J`, from `data.mass_chol`
    /// ([`ArmModel::factor_mass_matrix`]) and `self.jac`.
    pub fn dynamically_consistent_inverse(&mut self, data: &ArmData) -> Result<(), TaskSpaceError> {
        self.inverse_and_inertia(data)?;
        // N̄ = I − J̄ J
        self.nbar.gemm(-1.0, &self.jbar, &self.jac, 0.0);
        for i in 0..self.n {
            self.nbar[(i, i)] += 1.0;
        }
        Ok(())
    }

    /// `J̄` (eq. (36)) and `Λ` only, not the n×n `N̄`: for a caller that applies `N̄` to
    /// vectors ([`TaskSpace::projector_times`], [`TaskSpace::projector_transpose_times`],
    /// [`TaskSpace::projector_dot_times`]), as the controller does.
    pub fn inverse_and_inertia(&mut self, data: &ArmData) -> Result<(), TaskSpaceError> {
        let (n, m) = (self.n, self.m);
        // X = H⁻¹ Jᵀ
        for r in 0..m {
            for c in 0..n {
                self.x[(c, r)] = self.jac[(r, c)];
            }
            let mut col = self.x.column_mut(r);
            cholesky_solve_in_place(&data.mass_chol, n, &mut col);
        }
        // A = J X (m×m, SPD)
        self.a.gemm(1.0, &self.jac, &self.x, 0.0);
        cholesky_in_place(&self.a, &mut self.a_chol, m).map_err(TaskSpaceError::Singular)?;
        // Λ = A⁻¹
        self.lambda.fill(0.0);
        for c in 0..m {
            self.lambda[(c, c)] = 1.0;
            let mut col = self.lambda.column_mut(c);
            cholesky_solve_in_place(&self.a_chol, m, &mut col);
        }
        // J̄ = X Λ
        self.jbar.gemm(1.0, &self.x, &self.lambda, 0.0);
        Ok(())
    }

    /// `N̄ v = v − J̄ (J v)` into `out`, O(nm). Needs [`TaskSpace::inverse_and_inertia`].
    pub fn projector_times(&self, v: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let mut w = [0.0; 6];
        for (r, w) in w.iter_mut().enumerate().take(m) {
            *w = (0..n).map(|c| self.jac[(r, c)] * v[c]).sum();
        }
        for i in 0..n {
            out[i] = v[i] - (0..m).map(|r| self.jbar[(i, r)] * w[r]).sum::<f64>();
        }
    }

    /// `N̄ᵀ v = v − Jᵀ (J̄ᵀ v)` into `out`, O(nm) (the projection of joint torques, eqs. (52),
    /// (63)). Needs [`TaskSpace::inverse_and_inertia`].
    pub fn projector_transpose_times(&self, v: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let mut w = [0.0; 6];
        for (r, w) in w.iter_mut().enumerate().take(m) {
            *w = (0..n).map(|c| self.jbar[(c, r)] * v[c]).sum();
        }
        for i in 0..n {
            out[i] = v[i] - (0..m).map(|r| self.jac[(r, i)] * w[r]).sum::<f64>();
        }
    }

    /// `N̄̇ u` into `out` without forming `N̄̇` or `Ḣ` ([`TaskSpace::projector_dot`] forms
    /// both): with `w = J u` and `y = Λ w`, `N̄̇ u = −(J̄̇ w + J̄ J̇ u)`,
    /// `J̄̇ w = Ẋ y + X Λ̇ w`, `Λ̇ w = −Λ (J̇ X y + J Ẋ y)` and `Ẋ y = H⁻¹(J̇ᵀ y − Ḣ X y)`, so
    /// `Ḣ` is needed only times `X y = J̄ w` ([`ArmModel::mass_matrix_dot_times`], O(n)).
    /// Needs [`TaskSpace::inverse_and_inertia`], `self.jac_dot`, and the kinematics,
    /// velocities and inertias of `data`.
    pub fn projector_dot_times(&mut self, model: &ArmModel, data: &ArmData, u: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        assert!(m <= 6 && u.len() >= n && out.len() >= n, "projector_dot_times lengths");
        let (mut w, mut y, mut jdu, mut t) = ([0.0; 6], [0.0; 6], [0.0; 6], [0.0; 6]);
        for r in 0..m {
            w[r] = (0..n).map(|c| self.jac[(r, c)] * u[c]).sum();
            jdu[r] = (0..n).map(|c| self.jac_dot[(r, c)] * u[c]).sum();
        }
        for r in 0..m {
            y[r] = (0..m).map(|c| self.lambda[(r, c)] * w[c]).sum();
        }
        // z = X y (= J̄ w) into vec_n; Ḣ z into vec_n2.
        for c in 0..n {
            self.vec_n[c] = (0..m).map(|r| self.x[(c, r)] * y[r]).sum();
        }
        model.mass_matrix_dot_times(data, self.vec_n.as_slice(), self.vec_n2.as_mut_slice());
        // Ẋ y = H⁻¹ (J̇ᵀ y − Ḣ z) into vec_n2.
        for c in 0..n {
            self.vec_n2[c] = (0..m).map(|r| self.jac_dot[(r, c)] * y[r]).sum::<f64>() - self.vec_n2[c];
        }
        cholesky_solve_in_place(&data.mass_chol, n, &mut self.vec_n2);
        // t = J̇ z + J Ẋ y; Λ̇ w = −Λ t into y (y is no longer needed).
        for r in 0..m {
            t[r] = (0..n).map(|c| self.jac_dot[(r, c)] * self.vec_n[c] + self.jac[(r, c)] * self.vec_n2[c]).sum();
        }
        for r in 0..m {
            y[r] = -(0..m).map(|c| self.lambda[(r, c)] * t[c]).sum::<f64>();
        }
        // N̄̇ u = −(Ẋ y + X Λ̇ w + J̄ J̇ u).
        for i in 0..n {
            let xl: f64 = (0..m).map(|r| self.x[(i, r)] * y[r] + self.jbar[(i, r)] * jdu[r]).sum();
            out[i] = -(self.vec_n2[i] + xl);
        }
    }

    /// `N̄̇ = −(J̄̇ J + J̄ J̇)`, with `J̄̇ = Ẋ Λ + X Λ̇`, `Ẋ = H⁻¹(J̇ᵀ − Ḣ X)`,
    /// `Λ̇ = −Λ (J̇ X + J Ẋ) Λ`. Needs [`TaskSpace::dynamically_consistent_inverse`],
    /// `self.jac_dot` and `data.mass_matrix_dot` ([`ArmModel::mass_matrix_dot`]).
    pub fn projector_dot(&mut self, data: &ArmData) {
        let (n, m) = (self.n, self.m);
        // Ẋ = H⁻¹ (J̇ᵀ − Ḣ X)
        self.tmp_nm.gemm(1.0, &data.mass_matrix_dot, &self.x, 0.0);
        for r in 0..m {
            for c in 0..n {
                self.xdot[(c, r)] = self.jac_dot[(r, c)] - self.tmp_nm[(c, r)];
            }
            let mut col = self.xdot.column_mut(r);
            cholesky_solve_in_place(&data.mass_chol, n, &mut col);
        }
        // Λ̇ = −Λ (J̇ X + J Ẋ) Λ
        self.tmp_mm.gemm(1.0, &self.jac_dot, &self.x, 0.0);
        self.tmp_mm.gemm(1.0, &self.jac, &self.xdot, 1.0);
        self.a.gemm(1.0, &self.tmp_mm, &self.lambda, 0.0);
        self.lambda_dot.gemm(-1.0, &self.lambda, &self.a, 0.0);
        // J̄̇ = Ẋ Λ + X Λ̇
        self.jbar_dot.gemm(1.0, &self.xdot, &self.lambda, 0.0);
        self.jbar_dot.gemm(1.0, &self.x, &self.lambda_dot, 1.0);
        // N̄̇ = −(J̄̇ J + J̄ J̇)
        self.nbar_dot.gemm(-1.0, &self.jbar_dot, &self.jac, 0.0);
        self.nbar_dot.gemm(-1.0, &self.jbar, &self.jac_dot, 1.0);
    }
}
