//! PNG plots of a run, like the paper's figures: arm configurations sampled over time with
//! the obstacles and their `d_m` circles, and distance, tracking error and force against
//! time. Text uses the bundled DejaVu Sans (Bitstream Vera licence), so no system fonts
//! are needed.

use std::path::Path;
use std::sync::Once;

use nalgebra::Vector3;
use plotters::prelude::*;
use sim::distance::Shape;

use crate::metrics::RunResult;
use crate::spec::Plane;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled font is valid; a failure would only lose the text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn project(p: &Vector3<f64>, plane: Plane) -> (f64, f64) {
    match plane {
        Plane::Xy => (p.x, p.y),
        Plane::Xz => (p.x, p.z),
        Plane::Yz => (p.y, p.z),
    }
}

/// Write every plot of `result` into `dir`: configurations.png, distance.png,
/// tracking.png, force.png.
pub fn write_all(result: &RunResult, dir: &Path) -> PlotResult {
    register_font();
    configurations(result, &dir.join("configurations.png"))?;
    time_plot(
        &dir.join("distance.png"),
        &format!("{}: minimum distance", result.scenario.name),
        "distance [m]",
        &result.series.t_s,
        &[("links–obstacles", &result.series.min_distance_m, BLUE), ("arm–arm", &result.series.inter_arm_m, MAGENTA)],
        &[("d_m", result.scenario.controller.d_m_m), ("d_b", result.scenario.controller.d_b_m), ("contact", 0.0)],
    )?;
    time_plot(
        &dir.join("tracking.png"),
        &format!("{}: task tracking error", result.scenario.name),
        "‖x_d − x‖ [m]",
        &result.series.t_s,
        &[("tracking error", &result.series.tracking_error, RED)],
        &[],
    )?;
    time_plot(
        &dir.join("force.png"),
        &format!("{}: contact force", result.scenario.name),
        "force [N]",
        &result.series.t_s,
        &[
            ("contact force on the arm", &result.series.contact_force_n, BLACK),
            ("force sensor", &result.series.sensor_force_n, GREEN),
        ],
        &[],
    )?;
    Ok(())
}

fn configurations(result: &RunResult, path: &Path) -> PlotResult {
    let plane = result.scenario.plot.plane;
    let s = &result.series;
    let d_m = result.scenario.controller.d_m_m;
    // Bounds over every drawn point.
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for snap in &s.snapshots {
        for arm in &snap.arms {
            pts.extend(arm.iter().map(|p| project(p, plane)));
        }
        for o in &snap.obstacles {
            let (x, y) = project(&o.pose.p, plane);
            let r = 0.05 + result.scenario.controller.d_m_m;
            pts.push((x - r, y - r));
            pts.push((x + r, y + r));
        }
    }
    for path in s.target_path.iter().chain(&s.ee_path) {
        pts.extend(path.iter().map(|p| project(p, plane)));
    }
    if pts.is_empty() {
        return Ok(());
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in &pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let pad = 0.08 * (x1 - x0).max(y1 - y0).max(0.1);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let half = (x1 - x0).max(y1 - y0) / 2.0 + pad;
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (ax, ay) = match plane {
        Plane::Xy => ("x [m]", "y [m]"),
        Plane::Xz => ("x [m]", "z [m]"),
        Plane::Yz => ("y [m]", "z [m]"),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{} — {} ({})", result.scenario.name, result.metrics.method, result.scenario.description),
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .map_err(err)?;
    chart.configure_mesh().x_desc(ax).y_desc(ay).light_line_style(WHITE.mix(0.0)).draw().map_err(err)?;
    // Obstacles (last snapshot for static ones, all for moving) with d_m circles.
    let count = s.snapshots.len().max(1);
    for (k, snap) in s.snapshots.iter().enumerate() {
        let moving = result.scenario.obstacles.iter().any(|o| !matches!(o.path, crate::spec::PathSpec::Static));
        if !moving && k + 1 != count {
            continue;
        }
        let alpha = if moving { 0.15 + 0.6 * (k as f64 / count as f64) } else { 1.0 };
        for o in &snap.obstacles {
            let (x, y) = project(&o.pose.p, plane);
            let r = match &o.shape {
                Shape::Sphere { radius_m } => *radius_m,
                Shape::Capsule { radius_m, .. } => *radius_m,
                Shape::Box { half_extents_m } => half_extents_m.x.max(half_extents_m.y),
                Shape::ConvexHull { points_m } => points_m.iter().map(|p| p.xy().norm()).fold(0.0, f64::max),
            };
            draw_circle(&mut chart, (x, y), r, RGBColor(200, 60, 0).mix(alpha).filled())?;
            draw_circle(&mut chart, (x, y), r + d_m, RGBColor(200, 60, 0).mix(0.5 * alpha).stroke_width(1))?;
        }
    }
    // Desired and actual end-effector paths.
    for path in &s.target_path {
        chart
            .draw_series(LineSeries::new(path.iter().map(|p| project(p, plane)), RED.mix(0.8).stroke_width(2)))
            .map_err(err)?;
    }
    for path in &s.ee_path {
        chart.draw_series(LineSeries::new(path.iter().map(|p| project(p, plane)), GREEN.mix(0.8))).map_err(err)?;
    }
    // Arm configurations, light to dark over time.
    for (k, snap) in s.snapshots.iter().enumerate() {
        let shade = 0.2 + 0.8 * (k as f64 / count as f64);
        for arm in &snap.arms {
            chart
                .draw_series(LineSeries::new(
                    arm.iter().map(|p| project(p, plane)),
                    RGBColor(20, 40, 160).mix(shade).stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

fn draw_circle<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    c: (f64, f64),
    r: f64,
    style: ShapeStyle,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    let pts: Vec<(f64, f64)> = (0..=72)
        .map(|k| {
            let a = k as f64 / 72.0 * std::f64::consts::TAU;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect();
    if style.filled {
        chart.draw_series(std::iter::once(Polygon::new(pts, style))).map_err(err)?;
    } else {
        chart.draw_series(LineSeries::new(pts, style)).map_err(err)?;
    }
    Ok(())
}

fn time_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    t: &[f64],
    series: &[(&str, &Vec<f64>, RGBColor)],
    levels: &[(&str, f64)],
) -> PlotResult {
    if t.is_empty() {
        return Ok(());
    }
    let finite = |v: &f64| v.is_finite();
    let mut lo: f64 = levels.iter().map(|l| l.1).fold(f64::INFINITY, f64::min).min(0.0);
    let mut hi: f64 = levels.iter().map(|l| l.1).fold(f64::NEG_INFINITY, f64::max);
    for (_, v, _) in series {
        for x in v.iter().filter(|x| finite(x)) {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
    }
    if !hi.is_finite() || hi <= lo {
        hi = lo + 1.0;
    }
    let span = hi - lo;
    let root = BitMapBackend::new(path, (1000, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(38)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, (lo - 0.05 * span)..(hi + 0.08 * span))
        .map_err(err)?;
    chart.configure_mesh().x_desc("t [s]").y_desc(y_label).draw().map_err(err)?;
    for (name, v, color) in series {
        if v.is_empty() {
            continue;
        }
        let c = *color;
        chart
            .draw_series(LineSeries::new(
                t.iter().zip(v.iter()).filter(|(_, y)| y.is_finite()).map(|(a, b)| (*a, *b)),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    for (name, level) in levels {
        let c = RGBColor(120, 120, 120);
        chart
            .draw_series(LineSeries::new(vec![(0.0, *level), (t_end, *level)], c.mix(0.7)))
            .map_err(err)?
            .label(format!("{name} = {level:.3}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw().map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The colours of [`log_log`]'s curves, in order.
const CURVES: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A log–log plot of `series` (name, points (x, y) with x, y > 0) into `path` (PNG), with
/// horizontal `levels` (name, y) drawn dashed grey (targets). Used by `veer bench
/// plot-scaling` for step time against the number of obstacles.
pub fn log_log(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    levels: &[(String, f64)],
) -> PlotResult {
    register_font();
    let pts = || series.iter().flat_map(|(_, v)| v.iter()).filter(|(x, y)| *x > 0.0 && *y > 0.0);
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in pts().copied().chain(levels.iter().map(|l| (f64::NAN, l.1))) {
        if x.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
        }
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !(x0.is_finite() && y0.is_finite() && y0 > 0.0) {
        return Err(format!("{title}: no positive points to plot"));
    }
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0 / 1.5..y1 * 1.5).log_scale())
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw().map_err(err)?;
    for (k, (name, v)) in series.iter().enumerate() {
        let c = CURVES[k % CURVES.len()];
        let v: Vec<(f64, f64)> = v.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0).collect();
        chart
            .draw_series(LineSeries::new(v.clone(), c.stroke_width(2)))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(v.into_iter().map(|p| Circle::new(p, 3, c.filled()))).map_err(err)?;
    }
    for (name, level) in levels {
        let c = RGBColor(120, 120, 120);
        chart
            .draw_series(DashedLineSeries::new(vec![(x0 / 1.5, *level), (x1 * 1.5, *level)], 6, 4, c.into()))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Cumulative distributions of `series` (name, values) into `path` (PNG): for each value
/// `x` of a series, the share of its values ≤ `x`; a dashed vertical line at each of
/// `marks` (name, x), e.g. contact at 0. Used by `veer suite run` for the minimum distances.
pub fn cdf(
    path: &Path,
    title: &str,
    x_desc: &str,
    series: &[(String, Vec<f64>)],
    marks: &[(String, f64)],
) -> PlotResult {
    register_font();
    let finite = || series.iter().flat_map(|(_, v)| v.iter()).copied().filter(|x| x.is_finite());
    let (x0, x1) = finite()
        .chain(marks.iter().map(|m| m.1))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    if !(x0.is_finite() && x1.is_finite()) {
        return Err(format!("{title}: no finite values to plot"));
    }
    let pad = ((x1 - x0) * 0.05).max(1e-3);
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - pad..x1 + pad, 0.0..1.02)
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc("share of cases ≤ x").draw().map_err(err)?;
    for (k, (name, v)) in series.iter().enumerate() {
        let c = CURVES[k % CURVES.len()];
        let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mut steps = vec![(x0 - pad, 0.0)];
        for (i, x) in v.iter().enumerate() {
            steps.push((*x, i as f64 / n));
            steps.push((*x, (i + 1) as f64 / n));
        }
        steps.push((x1 + pad, 1.0));
        chart
            .draw_series(LineSeries::new(steps, c.stroke_width(2)))
            .map_err(err)?
            .label(format!("{name} ({} cases)", v.len()))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    for (name, x) in marks {
        let c = RGBColor(120, 120, 120);
        chart
            .draw_series(DashedLineSeries::new(vec![(*x, 0.0), (*x, 1.02)], 6, 4, c.into()))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Lines of `series` (name, points (x, y)) on linear axes from 0 into `path` (PNG), with
/// horizontal `levels` (name, y) drawn dashed grey (targets). Used by `veer bench cells` for
/// answered periods, latency and CPU time against the number of cells.
pub fn lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    levels: &[(String, f64)],
) -> PlotResult {
    register_font();
    let finite = || series.iter().flat_map(|(_, v)| v.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let x1 = finite().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let y1 = finite().map(|p| p.1).chain(levels.iter().map(|l| l.1)).fold(f64::NEG_INFINITY, f64::max);
    if !(x1.is_finite() && y1.is_finite() && x1 > 0.0 && y1 > 0.0) {
        return Err(format!("{title}: no positive points to plot"));
    }
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x1 * 1.05, 0.0..y1 * 1.1)
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw().map_err(err)?;
    for (k, (name, v)) in series.iter().enumerate() {
        let c = CURVES[k % CURVES.len()];
        let v: Vec<(f64, f64)> = v.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(v.clone(), c.stroke_width(2)))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(v.into_iter().map(|p| Circle::new(p, 3, c.filled()))).map_err(err)?;
    }
    for (name, level) in levels {
        let c = RGBColor(120, 120, 120);
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, *level), (x1 * 1.05, *level)], 6, 4, c.into()))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
