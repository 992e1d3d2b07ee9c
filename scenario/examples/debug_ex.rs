fn main() {
    let path = std::env::args().nth(1).unwrap();
    let s = scenario::catalog::load(&path).unwrap();
    let r = scenario::run(&s, |_| {}).unwrap();
    let c = &r.series.command_arm0;
    let mut jumps: Vec<(f64, f64, f64)> = (1..c.len()).map(|k| (c[k].iter().zip(&c[k - 1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max), r.series.t_s[k], r.series.min_distance_m[k])).collect();
    jumps.sort_by(|a, b| b.0.total_cmp(&a.0));
    for j in jumps.iter().take(8) { println!("jump {:.3} at t {:.3} d {:.4}", j.0, j.1, j.2); }
}
