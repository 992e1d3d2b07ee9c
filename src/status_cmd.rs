//! `veer status`: which services of a cell are alive (their liveliness tokens,
//! `veer/<cell>/health/<service>`), or, with `--wait`, wait until the named ones are — for
//! scripts that start a cell's services on several machines in order. With `--watch-s`
//! it prints every service that appears or goes, with the wall-clock time, for as long as
//! asked: how long a lost service takes to show (the link lease, `bus::LEASE_MS`).

use std::time::Duration;

use anyhow::anyhow;
use clap::Args;

/// `veer status`.
#[derive(Args, Debug)]
pub struct StatusArgs {
    /// Wait until these services are alive (comma-separated names as their tokens say:
    /// sim, control, perceive, view, record, replay), then say so; exit 1 after
    /// `--timeout-s` naming the missing ones.
    #[arg(long, value_delimiter = ',', value_name = "SERVICES")]
    pub wait: Vec<String>,
    /// How long `--wait` waits (s).
    #[arg(long, default_value_t = 20.0)]
    pub timeout_s: f64,
    /// Then watch the cell this long (s), printing a line `<unix time ms> alive|gone
    /// <service>` for every token that appears or goes (the ones alive at the start first).
    #[arg(long, value_name = "S")]
    pub watch_s: Option<f64>,
    /// The cell's session.
    #[command(flatten)]
    pub bus: bus::BusArgs,
}

/// Run `veer status`.
pub fn run(args: StatusArgs) -> Result<(), crate::CliError> {
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0 && args.timeout_s <= 3600.0) {
        return Err(crate::CliError::input(anyhow!(
            "--timeout-s {} is invalid: finite, above 0 and at most 3600",
            args.timeout_s
        )));
    }
    if let Some(w) = args.watch_s.filter(|w| !(w.is_finite() && *w > 0.0 && *w <= 7.0 * 86400.0)) {
        return Err(crate::CliError::input(anyhow!(
            "--watch-s {w} is invalid: finite, above 0 and at most a week (604800)"
        )));
    }
    crate::runtime(async move {
        let bus = bus::open(&args.bus).await?;
        let names: Vec<&str> = args.wait.iter().map(String::as_str).collect();
        let result = if names.is_empty() {
            Ok(())
        } else {
            crate::up::wait_alive(&bus, &names, Duration::from_secs_f64(args.timeout_s), || None).await
        };
        let alive = bus.alive().await;
        if let Err(e) = result {
            let _ = bus.close().await;
            return Err(e);
        }
        let mut alive = alive?;
        alive.sort();
        println!("cell {}: alive: {}", args.bus.cell, if alive.is_empty() { "none".into() } else { alive.join(", ") });
        if let Some(w) = args.watch_s {
            let watch = bus
                .watch_alive(|service, alive| {
                    let ms = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map(|d| d.as_millis())
                        .unwrap_or(0);
                    use std::io::Write;
                    let mut out = std::io::stdout().lock();
                    let _ = writeln!(out, "{ms} {} {service}", if alive { "alive" } else { "gone" });
                    let _ = out.flush();
                })
                .await?;
            tokio::select! {
                () = tokio::time::sleep(Duration::from_secs_f64(w)) => {}
                () = bus::wait_stop(bus::on_signals()) => {}
            }
            drop(watch);
        }
        let _ = bus.close().await;
        Ok(())
    })
}
