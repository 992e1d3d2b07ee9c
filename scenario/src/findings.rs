//! The paper's findings, checked on the runs of the built-in scenarios. Some findings
//! compare with a variant run (the same scenario without obstacles, or with a different
//! multi-obstacle rule), which is made here.

use std::collections::BTreeMap;

use avoidance::{Method, MultiObstacle};

use crate::metrics::RunResult;
use crate::{RunError, ScenarioError};

/// One finding and whether this run reproduces it.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Figure or section of the paper.
    pub figure: &'static str,
    /// What was measured.
    pub statement: String,
    /// Whether the finding holds.
    pub holds: bool,
}

fn get<'a>(runs: &'a BTreeMap<String, RunResult>, name: &str) -> Result<&'a RunResult, RunError> {
    runs.get(name)
        .ok_or_else(|| RunError::Setup(ScenarioError::Unknown(format!("{name} (needed by the findings)")).into()))
}

/// Check every finding on `runs` (keyed by scenario name; every scenario a finding uses
/// must be there, else an error names it). `run` runs the variants some findings compare
/// with (in process: `veer scenario run` passes its runner).
pub fn evaluate(
    runs: &BTreeMap<String, RunResult>,
    run: &mut dyn FnMut(&crate::Scenario) -> Result<RunResult, RunError>,
) -> Result<Vec<Finding>, RunError> {
    let mut out = Vec::new();
    let mm = |v: Option<f64>| v.map(|x| x * 1e3).unwrap_or(f64::NAN);

    // Fig. 4: EX keeps the links farther from the obstacle than AP with the same gains.
    let (ex, ap) = (&get(runs, "fig4a-ex")?.metrics, &get(runs, "fig4b-ap")?.metrics);
    out.push(Finding {
        figure: "Fig. 4",
        statement: format!(
            "EX keeps {:.1} mm, AP {:.1} mm from the obstacle (same gains)",
            mm(ex.min_distance_m),
            mm(ap.min_distance_m)
        ),
        holds: ex.min_distance_m > ap.min_distance_m,
    });

    // Fig. 5: PT tracks freely when far and gives up tracking when avoiding.
    let pt = get(runs, "fig5-pt")?;
    let (d_m, d_i) = (pt.scenario.controller.d_m_m, pt.scenario.controller.d_i_m);
    let s = &pt.series;
    let far =
        s.tracking_error.iter().zip(&s.min_distance_m).filter(|(_, d)| **d > d_i).map(|(e, _)| *e).fold(0.0, f64::max);
    // "Avoiding": the primary task is mostly active, λ > 0.5 (eq. (33)).
    let near =
        s.tracking_error.iter().zip(&s.activation).filter(|(_, l)| **l > 0.5).map(|(e, _)| *e).fold(0.0, f64::max);
    out.push(Finding {
        figure: "Fig. 5",
        statement: format!("PT tracking error {:.2} mm while farther than d_i = {:.0} mm, up to {:.1} mm while avoiding (λ > 0.5, d_m = {:.0} mm)", far * 1e3, d_i * 1e3, near * 1e3, d_m * 1e3),
        holds: far < 2e-3 && near > 10e-3,
    });

    // Figs. 6/7: a compliant null space lowers the contact force (not the impact).
    let (c, k) = (&get(runs, "fig6-cf-compliant")?.metrics, &get(runs, "fig7-cf-stiff")?.metrics);
    out.push(Finding {
        figure: "Figs. 6, 7",
        statement: format!(
            "CF contact impulse {:.2} N·s compliant vs {:.2} N·s stiff; impact {:.0} N vs {:.0} N",
            c.contact_impulse_n_s, k.contact_impulse_n_s, c.max_contact_force_n, k.max_contact_force_n
        ),
        holds: c.contact_impulse_n_s < k.contact_impulse_n_s && c.contact_time_s > 0.0,
    });

    // Fig. 10: TF lowers the contact force after the impact (same stiff null space as Fig. 7).
    let tf = &get(runs, "fig10-tf")?.metrics;
    out.push(Finding {
        figure: "Fig. 10",
        statement: format!(
            "TF contact impulse {:.2} N·s vs CF stiff {:.2} N·s, contact {:.3} s vs {:.3} s",
            tf.contact_impulse_n_s, k.contact_impulse_n_s, tf.contact_time_s, k.contact_time_s
        ),
        holds: tf.contact_impulse_n_s < k.contact_impulse_n_s && tf.contact_time_s < k.contact_time_s,
    });

    // Fig. 12 and Fig. 19: VF leaves tracking at the obstacle-free level (eq. (67)).
    let vf = get(runs, "fig12-vf")?;
    let mut free = vf.scenario.clone();
    free.obstacles.clear();
    let free = run(&free)?;
    out.push(Finding {
        figure: "Fig. 12",
        statement: format!(
            "VF max tracking error {:.2} mm with the obstacle, {:.2} mm without",
            vf.metrics.max_tracking_error_m * 1e3,
            free.metrics.max_tracking_error_m * 1e3
        ),
        holds: vf.metrics.max_tracking_error_m <= free.metrics.max_tracking_error_m + 1e-3,
    });
    let base = get(runs, "fig19-vf-0")?.metrics.max_tracking_error_m;
    for n in 1..=3 {
        let m = &get(runs, &format!("fig19-vf-{n}"))?.metrics;
        out.push(Finding {
            figure: "Fig. 19",
            statement: format!(
                "VF with {n} obstacle(s): max tracking error {:.2} mm vs {:.2} mm without",
                m.max_tracking_error_m * 1e3,
                base * 1e3
            ),
            holds: m.max_tracking_error_m <= base + 1e-3,
        });
    }

    // Fig. 15 and eq. (21): the weighted sum keeps joint velocities continuous.
    let ws = get(runs, "fig15-velocity")?;
    let mut nearest = ws.scenario.clone();
    nearest.controller.multi = MultiObstacle::Nearest;
    let nearest = run(&nearest)?;
    let (jw, jn) = (
        ws.metrics.max_command_jump_rad_s.unwrap_or(f64::NAN),
        nearest.metrics.max_command_jump_rad_s.unwrap_or(f64::NAN),
    );
    let (cw, cn) = (
        ws.metrics.command_jumps_over_1_rad_s.unwrap_or(usize::MAX),
        nearest.metrics.command_jumps_over_1_rad_s.unwrap_or(0),
    );
    out.push(Finding {
        figure: "Fig. 15, eq. (21)",
        statement: format!(
            "joint-velocity jumps > 1 rad/s per step: {cw} with the weighted sum, {cn} switching to the nearest (largest {jw:.2} vs {jn:.2} rad/s)"
        ),
        holds: cw * 4 < cn && jw < jn,
    });

    // Figs. 15 and 19 with the obstacles from the webcam (colour blobs on the table): the
    // same findings as with the script.
    let cam = &get(runs, "fig15-camera")?.metrics;
    let (cj, sj) = (cam.command_jumps_over_1_rad_s.unwrap_or(usize::MAX), cw);
    out.push(Finding {
        figure: "Fig. 15, camera",
        statement: format!(
            "obstacles from the webcam: {:.1} mm from the obstacles (script {:.1} mm), {cj} joint-velocity jumps > 1 rad/s (script {sj})",
            mm(cam.min_distance_m),
            mm(ws.metrics.min_distance_m)
        ),
        holds: cam.min_distance_m.is_some_and(|d| d > 0.0) && !cam.aborted && cj <= sj,
    });
    let cam = &get(runs, "fig19-vf-3-camera")?.metrics;
    out.push(Finding {
        figure: "Fig. 19, camera",
        statement: format!(
            "VF with 3 obstacles from the webcam: max tracking error {:.2} mm vs {:.2} mm without obstacles, {:.1} mm clear",
            cam.max_tracking_error_m * 1e3,
            base * 1e3,
            mm(cam.min_distance_m)
        ),
        holds: cam.max_tracking_error_m <= base + 1e-3 && cam.min_distance_m.is_some_and(|d| d > 0.0),
    });
    // The dual-LWR cell's depth camera: the box is the only obstacle (the arms are filtered
    // out of their own view), and PT keeps both arms clear of it.
    let depth = get(runs, "dual-lwr-depth")?;
    let mut blind = depth.scenario.clone();
    blind.duration_s = blind.duration_s.min(1.0);
    if let Some(c) = &mut blind.camera {
        c.depth.self_filter = false;
    }
    let blind = run(&blind)?;
    let (lo, hi) = (depth.metrics.perceived_obstacles_min, depth.metrics.perceived_obstacles_max);
    out.push(Finding {
        figure: "Kinect, self-filter",
        statement: format!(
            "depth camera: {}–{} obstacle(s) perceived for 1 box, {:.1} mm clear of it; without the self-filter the arms see {} obstacles",
            lo.unwrap_or(0),
            hi.unwrap_or(0),
            mm(depth.metrics.min_distance_m),
            blind.metrics.perceived_obstacles_max.unwrap_or(0)
        ),
        holds: lo == Some(1)
            && hi == Some(1)
            && depth.metrics.min_distance_m.is_some_and(|d| d > 0.0)
            && blind.metrics.perceived_obstacles_max.unwrap_or(0) > 1,
    });

    // Fig. 17: stiff CF pushes harder and harder until the task aborts; compliance helps.
    let st = get(runs, "fig17-cf-stiff")?;
    let first_contact = st.series.contact_force_n.iter().position(|f| *f > 0.0);
    let abort = st.metrics.abort_time_s;
    let grows = match (first_contact, abort) {
        (Some(k0), Some(ta)) => {
            let dt = st.scenario.dt_s();
            let k1 = ((ta / dt) as usize).saturating_sub(1).min(st.series.sensor_force_n.len().saturating_sub(1));
            let early = (k0 + (0.05 / dt) as usize).min(k1);
            st.series.sensor_force_n[k1] > st.series.sensor_force_n[early]
        }
        _ => false,
    };
    let (md, co) = (&get(runs, "fig17-cf-medium")?.metrics, &get(runs, "fig17-cf-compliant")?.metrics);
    out.push(Finding {
        figure: "Fig. 17",
        statement: format!(
            "stiff CF: sensor force grows to {:.1} N until the task aborts at {}; impulse {:.2} N·s medium vs {:.2} N·s compliant",
            st.metrics.max_sensor_force_n,
            abort.map(|t| format!("{t:.2} s")).unwrap_or_else(|| "never".into()),
            md.contact_impulse_n_s,
            co.contact_impulse_n_s
        ),
        holds: grows && st.metrics.aborted && !md.aborted && !co.aborted && co.contact_impulse_n_s < md.contact_impulse_n_s,
    });

    // Fig. 18: bumpers and virtual forces shorten the contact.
    let tb = &get(runs, "fig18-tf-bumpers")?.metrics;
    out.push(Finding {
        figure: "Fig. 18",
        statement: format!(
            "TF with bumpers: contact {:.3} s, impulse {:.2} N·s vs CF {:.3} s, {:.2} N·s",
            tb.contact_time_s, tb.contact_impulse_n_s, md.contact_time_s, md.contact_impulse_n_s
        ),
        holds: tb.contact_time_s > 0.0 && tb.contact_impulse_n_s < md.contact_impulse_n_s,
    });

    // Section 6.2: PT keeps the two LWRs apart; without avoidance they meet.
    let dual = get(runs, "dual-lwr-self-collision")?;
    let mut bare = dual.scenario.clone();
    bare.controller.d_m_m = 1e-3;
    bare.controller.d_i_m = 1.1e-3;
    bare.controller.d_b_m = 1e-4;
    let bare = run(&bare)?;
    out.push(Finding {
        figure: "Sec. 6.2",
        statement: format!(
            "PT keeps the arms {:.1} mm apart; without avoidance they come within {:.1} mm",
            mm(dual.metrics.min_inter_arm_distance_m),
            mm(bare.metrics.min_inter_arm_distance_m)
        ),
        holds: dual.metrics.min_inter_arm_distance_m.is_some_and(|d| d > 0.0)
            && bare.metrics.min_inter_arm_distance_m.unwrap_or(1.0)
                < 0.5 * dual.metrics.min_inter_arm_distance_m.unwrap_or(0.0),
    });

    // No proximity-based scenario (EX, AP, PT, VF) collides.
    let mut collided = Vec::new();
    for r in runs.values() {
        if matches!(r.scenario.controller.method, Method::Ex | Method::Ap | Method::Pt | Method::Vf) {
            let d = r
                .metrics
                .min_distance_m
                .unwrap_or(f64::INFINITY)
                .min(r.metrics.min_inter_arm_distance_m.unwrap_or(f64::INFINITY));
            if d <= 0.0 {
                collided.push(format!("{} ({:.1} mm)", r.scenario.name, d * 1e3));
            }
        }
    }
    let count = runs
        .values()
        .filter(|r| !r.scenario.controller.method.is_torque_level() || r.scenario.controller.method == Method::Vf)
        .count();
    out.push(Finding {
        figure: "all",
        statement: if collided.is_empty() {
            format!("none of the {count} EX/AP/PT/VF scenarios has a collision")
        } else {
            format!("collisions: {}", collided.join(", "))
        },
        holds: collided.is_empty(),
    });
    Ok(out)
}
