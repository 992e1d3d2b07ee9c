//! `veer model`: export a robot as URDF, evaluate its kinematics and dynamics.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use serde_json::{Map, Value, json};
use sim::Cell;

use crate::CliError;

/// `veer model …`
#[derive(Args, Debug)]
pub struct ModelArgs {
    #[command(subcommand)]
    command: ModelCommand,
}

#[derive(Subcommand, Debug)]
enum ModelCommand {
    /// Write the robot as URDF to stdout.
    Urdf {
        /// Built-in robot (`lab-arm`, `lwr`, `dual-lwr`) or a path to a URDF file.
        robot: String,
    },
    /// Evaluate kinematics and dynamics at the configurations of a JSON file.
    ///
    /// FILE holds a JSON list of objects {"q": [...], "qd": [...], "qdd": [...]}
    /// (rad, rad/s, rad/s²; qd and qdd default to zeros). Prints a JSON list with, per
    /// configuration: ee_pos (m), ee_rot (3×3 row-major), J (6×n, world-aligned, rows
    /// vx vy vz wx wy wz at the end-effector origin), H (n×n), h (Coriolis and centrifugal,
    /// N·m), g (gravity, N·m), tau = H·qdd + h + g (N·m). For a cell of several arms
    /// (dual-lwr) q holds all joints, arm 0 first, and each arm is reported under "arms".
    /// Bad input exits with code 2.
    Eval {
        /// Built-in robot (`lab-arm`, `lwr`, `dual-lwr`) or a path to a URDF file.
        robot: String,
        /// JSON file with the configurations (`-` for stdin).
        #[arg(long, value_name = "FILE")]
        configs: PathBuf,
    },
    /// List the built-in robots.
    List,
}

/// Run `veer model`.
pub fn run(args: ModelArgs) -> Result<(), CliError> {
    match args.command {
        ModelCommand::Urdf { robot } => {
            let cell = load_robot(&robot)?;
            let text = sim::urdf::to_urdf_string(&cell).context("exporting URDF")?;
            println!("{text}");
            Ok(())
        }
        ModelCommand::Eval { robot, configs } => {
            let cell = load_robot(&robot)?;
            let text = if configs == Path::new("-") {
                std::io::read_to_string(std::io::stdin()).context("cannot read stdin").map_err(CliError::input)?
            } else {
                std::fs::read_to_string(&configs)
                    .with_context(|| format!("cannot read configs file {}", configs.display()))
                    .map_err(CliError::input)?
            };
            let parsed =
                parse_configs(&text, cell.dof()).map_err(|e| CliError::input(anyhow!("{}: {e}", configs.display())))?;
            let out = evaluate(&cell, &parsed);
            let mut stdout = std::io::stdout().lock();
            serde_json::to_writer_pretty(&mut stdout, &out).context("writing JSON")?;
            writeln!(stdout).context("writing JSON")?;
            Ok(())
        }
        ModelCommand::List => {
            for name in sim::robots::BUILTIN_NAMES {
                let cell = sim::robots::builtin(name).ok_or_else(|| anyhow!("built-in {name} missing"))?;
                println!("{name:10} {} arm(s), {} joints", cell.arms.len(), cell.dof());
            }
            Ok(())
        }
    }
}

/// A built-in robot by name, or a URDF file.
pub fn load_robot(robot: &str) -> Result<Cell, CliError> {
    if let Some(cell) = sim::robots::builtin(robot) {
        return Ok(cell);
    }
    let path = Path::new(robot);
    if path.exists() {
        let import = sim::urdf::from_urdf_file(path).map_err(CliError::input)?;
        for w in &import.warnings {
            eprintln!("warning: {w}");
        }
        return Ok(import.cell);
    }
    Err(CliError::input(anyhow!(
        "unknown robot `{robot}`: expected one of {} or a path to a URDF file",
        sim::robots::BUILTIN_NAMES.join(", ")
    )))
}

/// One configuration to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
}

fn number(v: &Value, idx: usize, field: &str, k: usize) -> Result<f64, String> {
    let x = match v {
        // Out-of-range literals such as 1e999 parse to ±inf and are reported as not finite.
        Value::Number(n) => n
            .as_f64()
            .or_else(|| n.to_string().parse::<f64>().ok())
            .ok_or_else(|| format!("configuration {idx}: {field}[{k}] = {n} is not a number"))?,
        Value::String(s) => {
            return Err(format!("configuration {idx}: {field}[{k}] = \"{s}\" is a string; expected a finite number"));
        }
        other => return Err(format!("configuration {idx}: {field}[{k}] = {other} is not a number")),
    };
    if !x.is_finite() {
        return Err(format!("configuration {idx}: {field}[{k}] = {x} is not finite"));
    }
    Ok(x)
}

/// Parse and check the configurations file: a list of objects with `q` (required), `qd`,
/// `qdd`, each of `dof` finite numbers.
pub fn parse_configs(text: &str, dof: usize) -> Result<Vec<Config>, String> {
    let value: Value = serde_json::from_str(text).map_err(|e| format!("not valid JSON: {e}"))?;
    let list = value.as_array().ok_or("expected a JSON list of configurations")?;
    let mut out = Vec::with_capacity(list.len());
    for (idx, item) in list.iter().enumerate() {
        let obj = item.as_object().ok_or_else(|| format!("configuration {idx}: expected an object with \"q\""))?;
        if let Some(k) = obj.keys().find(|k| !matches!(k.as_str(), "q" | "qd" | "qdd")) {
            return Err(format!("configuration {idx}: unknown field \"{k}\" (expected q, qd, qdd)"));
        }
        let field = |name: &str, required: bool| -> Result<Vec<f64>, String> {
            match obj.get(name) {
                None if required => Err(format!("configuration {idx}: field \"{name}\" is missing")),
                None | Some(Value::Null) if !required => Ok(vec![0.0; dof]),
                None | Some(Value::Null) => Err(format!("configuration {idx}: field \"{name}\" is null")),
                Some(Value::Array(a)) => {
                    if a.len() != dof {
                        return Err(format!(
                            "configuration {idx}: field \"{name}\" has {} values; the robot has {dof} joints",
                            a.len()
                        ));
                    }
                    a.iter().enumerate().map(|(k, v)| number(v, idx, name, k)).collect()
                }
                Some(other) => Err(format!("configuration {idx}: field \"{name}\" = {other} is not a list of numbers")),
            }
        };
        out.push(Config { q: field("q", true)?, qd: field("qd", false)?, qdd: field("qdd", false)? });
    }
    Ok(out)
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Value {
    Value::Array((0..m.nrows()).map(|r| Value::from((0..m.ncols()).map(|c| m[(r, c)]).collect::<Vec<_>>())).collect())
}

/// Evaluate every configuration on every arm of the cell, as the JSON `veer model eval`
/// prints.
pub fn evaluate(cell: &Cell, configs: &[Config]) -> Value {
    let mut evaluator = sim::report::Evaluator::new(cell);
    let mut results = Vec::with_capacity(configs.len());
    for cfg in configs {
        let mut arms: Vec<Value> = evaluator
            .evaluate(cell, &cfg.q, &cfg.qd, &cfg.qdd)
            .into_iter()
            .map(|e| {
                let n = e.jacobian.ncols();
                let jac = nalgebra::DMatrix::from_fn(6, n, |r, c| e.jacobian[(r, c)]);
                let rot = nalgebra::DMatrix::from_fn(3, 3, |r, c| e.ee_rot[(r, c)]);
                let mut m = Map::new();
                m.insert("ee_pos".into(), json!([e.ee_pos.x, e.ee_pos.y, e.ee_pos.z]));
                m.insert("ee_rot".into(), rows(&rot));
                m.insert("J".into(), rows(&jac));
                m.insert("H".into(), rows(&e.mass_matrix));
                m.insert("h".into(), json!(e.coriolis.as_slice()));
                m.insert("g".into(), json!(e.gravity.as_slice()));
                m.insert("tau".into(), json!(e.tau.as_slice()));
                Value::Object(m)
            })
            .collect();
        if arms.len() == 1 {
            results.push(arms.remove(0));
        } else {
            results.push(json!({ "arms": arms }));
        }
    }
    Value::Array(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_configs_with_location() {
        let e = parse_configs(r#"[{"q":[0,0,0,0]},{"q":[0,0,0]}]"#, 4).unwrap_err();
        assert!(e.contains("configuration 1") && e.contains("\"q\"") && e.contains("3 values"), "{e}");
        let e = parse_configs(r#"[{"q":[0,0,0,"NaN"]}]"#, 4).unwrap_err();
        assert!(e.contains("q[3]") && e.contains("finite"), "{e}");
        let e = parse_configs(r#"[{"q":[0,0,0,0],"qd":[1e999,0,0,0]}]"#, 4).unwrap_err();
        assert!(e.contains("configuration 0") && e.contains("qd"), "{e}");
        let e = parse_configs(r#"[{"q":[0,0,0,0],"x":1}]"#, 4).unwrap_err();
        assert!(e.contains("unknown field"), "{e}");
        assert!(parse_configs("{", 4).unwrap_err().contains("not valid JSON"));
        let ok = parse_configs(r#"[{"q":[0,1,2,3],"qdd":[1,1,1,1]}]"#, 4).unwrap();
        assert_eq!(ok[0].qd, vec![0.0; 4]);
    }
}
