//! The `veer` command: robot models, and (in later issues) scenarios, services, benchmarks.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod model_cmd;
mod scenario_cmd;

/// On-line obstacle avoidance for redundant robot arms (Žlajpah & Petrič).
#[derive(Parser, Debug)]
#[command(name = "veer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Robot models: export as URDF, evaluate kinematics and dynamics.
    Model(model_cmd::ModelArgs),
    /// Scenarios: the paper's figures and experiments, run headless in simulated time.
    Scenario(scenario_cmd::ScenarioArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(args) => model_cmd::run(args),
        Command::Scenario(args) => scenario_cmd::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// An error for the user, with the exit code it maps to: 2 for bad input, 1 otherwise.
#[derive(Debug)]
pub struct CliError {
    inner: anyhow::Error,
    code: u8,
}

impl CliError {
    /// Bad input from the user (file, flag, value): exit code 2.
    pub fn input(e: impl Into<anyhow::Error>) -> Self {
        Self { inner: e.into(), code: 2 }
    }

    fn exit_code(&self) -> u8 {
        self.code
    }
}

impl From<anyhow::Error> for CliError {
    fn from(inner: anyhow::Error) -> Self {
        Self { inner, code: 1 }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if f.alternate() { write!(f, "{:#}", self.inner) } else { write!(f, "{}", self.inner) }
    }
}
