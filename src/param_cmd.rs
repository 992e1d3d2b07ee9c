//! `veer param get SERVICE` and `veer param set SERVICE JSON`: a service's parameters, read
//! (`veer/<cell>/params/<service>`) or changed (`veer/<cell>/params/<service>/set/<identity>`,
//! `bus::serve_params`). In a secured cell reading is open to every member and changing to the
//! `operator` identity only (`veer certs` makes it: `--zenoh-config DIR/operator.json5`); the
//! service logs every change with the identity that made it.

use std::time::Duration;

use anyhow::anyhow;
use clap::{Args, Subcommand};

/// `veer param`.
#[derive(Args, Debug)]
pub struct ParamArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: ParamAction,
}

/// The flags of both actions.
#[derive(Args, Debug)]
pub struct ParamSession {
    /// How long to wait for the service's answer (s).
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
    /// The cell's session (a secured cell: the operator's `--zenoh-config` to change).
    #[command(flatten)]
    pub bus: bus::BusArgs,
}

/// What `veer param` does.
#[derive(Subcommand, Debug)]
pub enum ParamAction {
    /// Print a service's parameters as JSON (sim, control, perceive, view).
    Get {
        /// The service, as its liveliness token names it.
        service: String,
        /// The session.
        #[command(flatten)]
        session: ParamSession,
    },
    /// Change some of a service's parameters: a JSON object of the ones to change, e.g.
    /// '{"d_m_m": 0.15}'. Validated by the service (a refusal names the parameter and value
    /// and changes nothing); prints the parameters in force after it.
    Set {
        /// The service, as its liveliness token names it.
        service: String,
        /// The parameters to change, a JSON object.
        json: String,
        /// The identity the change is made as (the last chunk of its key): the secured cell
        /// lets only `operator` change parameters, and checks that the session is the
        /// operator's (certificate and login).
        #[arg(long = "as", default_value = "operator", value_name = "IDENTITY")]
        identity: String,
        /// The session.
        #[command(flatten)]
        session: ParamSession,
    },
}

/// Run `veer param`.
pub fn run(args: ParamArgs) -> Result<(), crate::CliError> {
    let session = match &args.action {
        ParamAction::Get { session, .. } | ParamAction::Set { session, .. } => session,
    };
    if !(session.timeout_s.is_finite() && session.timeout_s > 0.0 && session.timeout_s <= 600.0) {
        return Err(crate::CliError::input(anyhow!(
            "--timeout-s {} is invalid: finite, above 0 and at most 600",
            session.timeout_s
        )));
    }
    let (service, change) = match &args.action {
        ParamAction::Get { service, .. } => (service.clone(), None),
        ParamAction::Set { service, json, identity, .. } => {
            let value: serde_json::Value =
                serde_json::from_str(json).map_err(|e| crate::CliError::input(anyhow!("{json:?} is not JSON: {e}")))?;
            if !value.is_object() {
                return Err(crate::CliError::input(anyhow!(
                    "{json:?} is not a JSON object: give the parameters to change, e.g. '{{\"d_m_m\": 0.15}}'"
                )));
            }
            if identity.is_empty() || identity.contains(['/', '*', '$', '?', '#']) {
                return Err(crate::CliError::input(anyhow!(
                    "--as `{identity}` is not an identity: one key chunk, without / * $ ? #"
                )));
            }
            (service.clone(), Some((identity.clone(), json.clone())))
        }
    };
    let Some(service) = protocol::Service::ALL.into_iter().find(|s| s.name() == service) else {
        let names: Vec<&str> = protocol::Service::ALL.iter().map(|s| s.name()).collect();
        return Err(crate::CliError::input(anyhow!("`{service}` is not a service: one of {}", names.join(", "))));
    };
    let timeout = Duration::from_secs_f64(session.timeout_s);
    let bus_args = session.bus.clone();
    crate::runtime(async move {
        let bus = bus::open(&bus_args).await?;
        let change = change.as_ref().map(|(i, j)| (i.as_str(), j.as_str()));
        let result = bus.params(service, change, timeout).await;
        let _ = bus.close().await;
        let value = result?;
        println!("{}", serde_json::to_string_pretty(&value)?);
        Ok(())
    })
}
