//! EX (19), (21)–(22) and AP (24)–(25): the avoiding velocity `ẋ_o = α_v v_o` (17)–(18)
//! of each critical point in the 1-D space of its distance vector.
//!
//! * EX: `Σ w_i α_h,i (J_do,i N)# (ẋ_o,i − J_do,i J#ẋ_c)`, α_h of (20), weights (22).
//! * AP: `N Σ J_do,i# ẋ_o,i`, without the compensation.

use super::{Controller, Gains};
use crate::gains;
use crate::io::StepOutput;
use crate::params::{Method, MultiObstacle};

impl Controller {
    /// Add the EX or AP avoidance term to `qdot` (which holds the task term `J#ẋ_c`, also
    /// in `tmp_n`). `cartesian`: a Cartesian task is running (so `N` applies).
    pub(super) fn ex_ap(&mut self, out: &mut StepOutput, p: &Gains, cartesian: bool, nearest: Option<usize>) {
        let n = self.model.dof();
        let count = out.status.critical.len();
        for k in 0..count {
            self.dist[k] = out.status.critical[k].distance_m;
        }
        gains::weights(&self.dist[..count], p.d_i, &mut self.w[..count]);
        // AP's Σ J_do,k# ẋ_o,k, summed here and projected by N once after the loop (N is
        // linear: one n×n product instead of one per critical point).
        self.tmp_n2.fill(0.0);
        for k in 0..count {
            let use_it = match p.multi {
                MultiObstacle::WeightedSum => true,
                MultiObstacle::Nearest => Some(k) == nearest,
            };
            if !use_it {
                continue;
            }
            let c = &mut out.status.critical[k];
            let alpha_v = gains::alpha_v(c.distance_m, p.d_m, p.order);
            let xo = alpha_v * p.v0;
            c.activation = alpha_v;
            if p.method == Method::Ex {
                let alpha_h = gains::alpha_h(c.distance_m, p.d_m, p.d_i);
                let weight = if p.multi == MultiObstacle::Nearest { 1.0 } else { self.w[k] };
                c.alpha_h = alpha_h;
                c.weight = weight;
                if alpha_h * weight == 0.0 {
                    continue;
                }
                // r = J_do N (or J_do when the task is aborted); (J_do N)# = rᵀ / (r rᵀ)
                for col in 0..n {
                    self.row[col] = if cartesian {
                        (0..n).map(|i| self.jdo[(k, i)] * self.nproj[(i, col)]).sum()
                    } else {
                        self.jdo[(k, col)]
                    };
                }
                let s: f64 = self.row.iter().map(|x| x * x).sum::<f64>() + p.damping_1d * p.damping_1d;
                // J_do J# ẋ_c = J_do · tmp_n
                let comp: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.tmp_n[i]).sum();
                let scale = alpha_h * weight * (xo - comp) / s;
                for i in 0..n {
                    self.qdot[i] += scale * self.row[i];
                }
            } else {
                if xo == 0.0 {
                    continue;
                }
                // J_do# ẋ_o, J_do# = J_doᵀ / (J_do J_doᵀ)
                let s: f64 =
                    (0..n).map(|i| self.jdo[(k, i)] * self.jdo[(k, i)]).sum::<f64>() + p.damping_1d * p.damping_1d;
                for i in 0..n {
                    self.tmp_n2[i] += self.jdo[(k, i)] * xo / s;
                }
            }
        }
        if p.method == Method::Ap {
            for i in 0..n {
                let v: f64 =
                    if cartesian { (0..n).map(|j| self.nproj[(i, j)] * self.tmp_n2[j]).sum() } else { self.tmp_n2[i] };
                self.qdot[i] += v;
            }
        }
    }
}
