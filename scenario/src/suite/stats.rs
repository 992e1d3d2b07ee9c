//! What the suite measures per run ([`Outcome`]) and its tables ([`summarize`]): per family,
//! method and class, the share of successes (task completed, no collision, no abort),
//! collisions and aborts, percentiles of the minimum distance, the tracking error and the
//! step time.

use serde::Serialize;

use super::{COMPLETED_ERROR, Case, Class, Family};
use crate::RunResult;

/// One run of one case with one method.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// The family.
    pub family: Family,
    /// The case's seed.
    pub seed: u64,
    /// The case's class.
    pub class: Class,
    /// Method label.
    pub method: String,
    /// The smallest distance to an obstacle or the other arm (m; negative: penetration).
    pub min_distance_m: f64,
    /// A link touched an obstacle or the other arm.
    pub collided: bool,
    /// The task was aborted.
    pub aborted: bool,
    /// Not aborted, and (Cartesian tasks) the last tracking error below [`COMPLETED_ERROR`].
    pub completed: bool,
    /// Completed without a collision.
    pub success: bool,
    /// RMS tracking error (m; rad for joint tasks).
    pub rms_tracking_error: f64,
    /// Largest tracking error.
    pub max_tracking_error: f64,
    /// The step time's 99th percentile (µs).
    pub step_p99_us: f64,
    /// After an abort, how much closer than allowed a link came (m; 0 when none did): the
    /// smallest link–obstacle distance after the abort step against the distance at it, or,
    /// when smaller, the smallest distance after it of the same case with the arms commanded
    /// to stop at the abort (`braked`: a link closing fast runs on while its arm brakes —
    /// the servo's lag, the torque limits — which no command takes back). `None` without an
    /// abort or without the braked run.
    pub closer_after_abort_m: Option<f64>,
    /// The QP baseline: steps whose program did not solve (each held the arm).
    pub solver_failures: Option<u64>,
}

impl Outcome {
    /// The outcome of `run`, a run of `case`; `braked` is the same run with the arms
    /// commanded to stop from its abort on, when it aborted
    /// ([`Outcome::closer_after_abort_m`]).
    pub fn of(case: &Case, run: &RunResult, braked: Option<&RunResult>) -> Self {
        let m = &run.metrics;
        let min_distance_m =
            m.min_distance_m.into_iter().chain(m.min_inter_arm_distance_m).fold(f64::INFINITY, f64::min);
        let last_error = run.series.tracking_error.last().copied().unwrap_or(f64::INFINITY);
        let collided = min_distance_m < 0.0;
        // A joint-space motion of the dual cell never ends (it oscillates to the end of the
        // run, and an arm avoiding the other deviates from it by design): completed when not
        // aborted. A Cartesian task: also on its path at the end.
        let completed = !m.aborted && (case.class == Class::JointSpace || last_error < COMPLETED_ERROR);
        Outcome {
            family: case.family,
            seed: case.seed,
            class: case.class,
            method: m.method.clone(),
            min_distance_m,
            collided,
            aborted: m.aborted,
            completed,
            success: completed && !collided,
            rms_tracking_error: m.rms_tracking_error_m,
            max_tracking_error: m.max_tracking_error_m,
            step_p99_us: m.step_time_us.p99,
            closer_after_abort_m: m.abort_time_s.zip(braked).and_then(|(t, b)| closer_after_abort(run, t, b)),
            solver_failures: m.solver_failures,
        }
    }
}

/// [`Outcome::closer_after_abort_m`] of `run`, aborted at `t_abort_s`, against `braked`, the
/// same case with the arms commanded to stop from `t_abort_s` on.
pub fn closer_after_abort(run: &RunResult, t_abort_s: f64, braked: &RunResult) -> Option<f64> {
    let k = run.series.t_s.iter().position(|&t| t >= t_abort_s - 1e-9)?;
    let after = |d: &[f64]| d.get(k + 1..).map_or(f64::INFINITY, |d| d.iter().copied().fold(f64::INFINITY, f64::min));
    let d = &run.series.min_distance_m;
    let allowed = d[k].min(after(&braked.series.min_distance_m));
    Some((allowed - after(d)).max(0.0))
}

/// One row of a family's table: a method on one class of cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The family.
    pub family: Family,
    /// Method label.
    pub method: String,
    /// The class (all of the family's cases when `None`).
    pub class: Option<Class>,
    /// Cases.
    pub cases: usize,
    /// Shares (0–1) of successes, collisions and aborts.
    pub success: f64,
    /// Share of runs with a collision.
    pub collision: f64,
    /// Share of runs with an abort.
    pub abort: f64,
    /// Minimum distance percentiles 5, 50, 95 (m).
    pub min_distance_p5_m: f64,
    /// Median minimum distance (m).
    pub min_distance_p50_m: f64,
    /// 95th percentile of the minimum distance (m).
    pub min_distance_p95_m: f64,
    /// Median RMS tracking error.
    pub rms_tracking_error_p50: f64,
    /// 95th percentile of the largest tracking error.
    pub max_tracking_error_p95: f64,
    /// Median of the runs' 99th-percentile step times (µs).
    pub step_p99_us_p50: f64,
    /// Aborted runs in which a link came closer after the abort than allowed by more than
    /// [`CLOSER_TOLERANCE_M`] ([`Outcome::closer_after_abort_m`]).
    pub abort_rule_broken: usize,
    /// The most any aborted run came closer than allowed (m; 0 without aborts).
    pub closer_after_abort_max_m: f64,
}

/// How much closer than allowed after an abort still counts as keeping the rule (m): a
/// hundredth of a millimetre, below what any sensor resolves (the closest the suite has
/// come within it is 1.7 µm, the velocity loop's last step).
pub const CLOSER_TOLERANCE_M: f64 = 1e-5;

/// The `p`-th percentile (0–100) of `v` by linear interpolation; NaN when empty.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let x = p.clamp(0.0, 100.0) / 100.0 * (s.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x.fract());
    if i + 1 < s.len() { s[i] + f * (s[i + 1] - s[i]) } else { s[i] }
}

/// The rows of every (family, method): one over all cases, and one per class when the
/// family has more than one.
pub fn summarize(outcomes: &[Outcome]) -> Vec<Row> {
    let mut keys: Vec<(Family, String)> = outcomes.iter().map(|o| (o.family, o.method.clone())).collect();
    keys.sort_by_key(|(f, m)| (*f, method_rank(m)));
    keys.dedup();
    let mut rows = Vec::new();
    for (family, method) in keys {
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.family == family && o.method == method).collect();
        let mut classes: Vec<Class> = of.iter().map(|o| o.class).collect();
        classes.sort();
        classes.dedup();
        rows.push(row(family, &method, None, &of));
        if classes.len() > 1 {
            for c in classes {
                let sub: Vec<&Outcome> = of.iter().copied().filter(|o| o.class == c).collect();
                rows.push(row(family, &method, Some(c), &sub));
            }
        }
    }
    rows
}

fn method_rank(m: &str) -> usize {
    ["EX", "AP", "PT", "QP", "CF", "TF", "VF"].iter().position(|x| *x == m).unwrap_or(usize::MAX)
}

fn row(family: Family, method: &str, class: Option<Class>, of: &[&Outcome]) -> Row {
    let n = of.len();
    let share = |f: &dyn Fn(&Outcome) -> bool| of.iter().filter(|o| f(o)).count() as f64 / n.max(1) as f64;
    let d: Vec<f64> = of.iter().map(|o| o.min_distance_m).collect();
    let rms: Vec<f64> = of.iter().map(|o| o.rms_tracking_error).collect();
    let max: Vec<f64> = of.iter().map(|o| o.max_tracking_error).collect();
    let step: Vec<f64> = of.iter().map(|o| o.step_p99_us).collect();
    Row {
        family,
        method: method.to_string(),
        class,
        cases: n,
        success: share(&|o| o.success),
        collision: share(&|o| o.collided),
        abort: share(&|o| o.aborted),
        min_distance_p5_m: percentile(&d, 5.0),
        min_distance_p50_m: percentile(&d, 50.0),
        min_distance_p95_m: percentile(&d, 95.0),
        rms_tracking_error_p50: percentile(&rms, 50.0),
        max_tracking_error_p95: percentile(&max, 95.0),
        step_p99_us_p50: percentile(&step, 50.0),
        abort_rule_broken: of.iter().filter(|o| o.closer_after_abort_m.is_some_and(|c| c > CLOSER_TOLERANCE_M)).count(),
        closer_after_abort_max_m: of.iter().filter_map(|o| o.closer_after_abort_m).fold(0.0, f64::max),
    }
}

/// The rows as a markdown table (distances and errors in mm; mrad for joint tasks).
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| family | method | class | cases | success | collision | abort | d_min p5 / p50 / p95 (mm) | tracking rms p50 / max p95 (mm) | step p99 (µs) | closer after abort: runs, max (mm) |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let pct = |x: f64| format!("{:.0} %", 100.0 * x);
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} / {:.1} / {:.1} | {:.1} / {:.1} | {:.1} | {}, {:.2} |\n",
            r.family.label(),
            r.method,
            r.class.map_or("all", Class::label),
            r.cases,
            pct(r.success),
            pct(r.collision),
            pct(r.abort),
            r.min_distance_p5_m * 1e3,
            r.min_distance_p50_m * 1e3,
            r.min_distance_p95_m * 1e3,
            r.rms_tracking_error_p50 * 1e3,
            r.max_tracking_error_p95 * 1e3,
            r.step_p99_us_p50,
            r.abort_rule_broken,
            r.closer_after_abort_max_m * 1e3,
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate() {
        let v = [4.0, 1.0, 3.0, 2.0, 5.0];
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 50.0), 3.0);
        assert_eq!(percentile(&v, 100.0), 5.0);
        assert!((percentile(&v, 10.0) - 1.4).abs() < 1e-12);
        assert!(percentile(&[], 50.0).is_nan());
    }

    fn outcome(method: &str, class: Class, d: f64, aborted: bool) -> Outcome {
        Outcome {
            family: Family::Planar,
            seed: 0,
            class,
            method: method.into(),
            min_distance_m: d,
            collided: d < 0.0,
            aborted,
            completed: !aborted,
            success: !aborted && d >= 0.0,
            rms_tracking_error: 0.001,
            max_tracking_error: 0.002,
            step_p99_us: 3.0,
            closer_after_abort_m: None,
            solver_failures: None,
        }
    }

    #[test]
    fn rows_count_shares_per_method_and_class() {
        let o = [
            outcome("AP", Class::Feasible, 0.01, false),
            outcome("EX", Class::Feasible, 0.02, false),
            Outcome { closer_after_abort_m: Some(0.002), ..outcome("EX", Class::Conflicting, -0.001, true) },
            Outcome {
                closer_after_abort_m: Some(CLOSER_TOLERANCE_M / 2.0),
                ..outcome("EX", Class::Feasible, 0.03, true)
            },
        ];
        let rows = summarize(&o);
        // EX first (the paper's order), then its classes; AP has one class: one row.
        let labels: Vec<(String, Option<Class>)> = rows.iter().map(|r| (r.method.clone(), r.class)).collect();
        assert_eq!(
            labels,
            [
                ("EX".into(), None),
                ("EX".into(), Some(Class::Feasible)),
                ("EX".into(), Some(Class::Conflicting)),
                ("AP".into(), None)
            ]
        );
        let ex = &rows[0];
        assert_eq!(ex.cases, 3);
        assert!((ex.success - 1.0 / 3.0).abs() < 1e-12 && (ex.collision - 1.0 / 3.0).abs() < 1e-12);
        assert!((ex.abort - 2.0 / 3.0).abs() < 1e-12);
        // One abort broke the rule, the other came closer by less than the tolerance.
        assert_eq!((ex.abort_rule_broken, ex.closer_after_abort_max_m), (1, 0.002));
        assert_eq!(rows[3].abort_rule_broken, 0);
        assert_eq!(rows[1].cases, 2);
        assert_eq!(rows[1].min_distance_p50_m, 0.025);
        assert!(markdown(&rows).lines().count() == 6, "{}", markdown(&rows));
    }
}
