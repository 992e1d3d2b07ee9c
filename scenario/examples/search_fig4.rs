//! Search obstacle placements for the Fig. 4 scenarios (development aid).
fn main() {
    let base = std::fs::read_to_string("scenarios/fig4a-ex.toml").unwrap();
    let mut results = vec![];
    for lx in [0.35, 0.45, 0.55] {
        for dir in [1.0, -1.0] {
            for ox10 in 1..=10 {
                for oy10 in -8..=6 {
                    let (ox, oy) = (ox10 as f64 * 0.05, oy10 as f64 * 0.05);
                    let mut row = vec![];
                    for (m, dm, di, db) in [("ex", 0.2, 0.3, 0.005), ("ap", 0.2, 0.3, 0.005), ("ex", 0.0011, 0.0012, 0.001)] {
                        let text = base
                            .replace("method = \"ex\"", &format!("method = \"{m}\""))
                            .replace("d_m_m = 0.2", &format!("d_m_m = {dm}"))
                            .replace("d_i_m = 0.3", &format!("d_i_m = {di}"))
                            .replace("d_b_m = 0.01", &format!("d_b_m = {db}"))
                            .replace("from_m = [0.35, -0.2, 0.0], to_m = [0.35, 0.2, 0.0]", &format!("from_m = [{lx}, {}, 0.0], to_m = [{lx}, {}, 0.0]", -0.25 * dir, 0.25 * dir))
                            .replace("position_m = [0.22, -0.08, 0.0]", &format!("position_m = [{ox}, {oy}, 0.0]"));
                        let Ok(s) = scenario::Scenario::from_toml(&text, "x") else { row.push(None); continue };
                        match scenario::run(&s, |_| {}) {
                            Ok(r) => row.push(Some((r.series.min_distance_m[0], r.metrics.min_distance_m.unwrap_or(9.0), r.metrics.max_tracking_error_m, r.metrics.aborted))),
                            Err(_) => row.push(None),
                        }
                    }
                    if let [Some(ex), Some(ap), Some(bl)] = row[..] {
                        if ex.0 > 0.1 && bl.1 < 0.0 && !ex.3 && !ap.3 && ex.1 > 0.0 && ap.1 > 0.0 && ex.2 < 0.01 && ap.2 < 0.01 {
                            results.push((ex.1 - ap.1, lx, dir, ox, oy, ex, ap, bl));
                        }
                    }
                }
            }
        }
    }
    results.sort_by(|a, b| b.0.total_cmp(&a.0));
    for r in results.iter().take(25) {
        println!("{r:?}");
    }
}
