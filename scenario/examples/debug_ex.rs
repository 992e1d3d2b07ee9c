use ::controller::MethodKind;
use nalgebra::Vector3;
use sim::distance::ObstacleSet;
fn main() {
    let s = scenario::catalog::load("/tmp/t.toml").unwrap();
    let r = scenario::run(&s, |_| {}).unwrap();
    dump(&r);
    let last = r.series.snapshots.last().unwrap();
    let arm = &last.arms[0];
    println!("chain {:?}", arm.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>());
    // angles
    let mut prev = 0.0;
    for w in arm.windows(2).skip(0) { let d = w[1]-w[0]; if d.norm() < 1e-9 {continue}; let a = d.y.atan2(d.x); println!("rel {:.1} deg", (a-prev).to_degrees()); prev = a; }
    let cmd = r.series.command_arm0.last().unwrap();
    println!("cmd {:?}", cmd);
    let _ = (Vector3::<f64>::zeros(), MethodKind::Ex);
    let _ = ObstacleSet::default();
}
#[allow(dead_code)]
fn dump(r: &scenario::RunResult) {
    for (k, c) in r.series.command_arm0.iter().enumerate().step_by(10).take(60) {
        println!("{:.3} err {:.4} d {:.4} cmd {:?}", r.series.t_s[k], r.series.tracking_error[k], r.series.min_distance_m[k], c.iter().map(|x| (x * 100.0).round() / 100.0).collect::<Vec<_>>());
    }
}
