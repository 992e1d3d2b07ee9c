//! Where the bridge's Rerun stream goes: a running viewer (`--viewer [URL]`), a file
//! (`--save FILE.rrd`), a viewer started here (`--spawn`), or several at once.

use std::path::PathBuf;

use rerun::RecordingStream;
use rerun::sink::{FileSink, GrpcSink, LogSink};

use crate::{INSTALL_HINT, ViewerError};

/// The viewer's default gRPC proxy address.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The sinks of one recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sinks {
    /// Stream to a running viewer at this URL.
    pub connect: Option<String>,
    /// Write an `.rrd` file.
    pub save: Option<PathBuf>,
    /// Start the `rerun` viewer (from PATH) and stream to it.
    pub spawn: bool,
}

impl Sinks {
    /// Whether any sink is set.
    pub fn any(&self) -> bool {
        self.connect.is_some() || self.save.is_some() || self.spawn
    }
}

/// Open a recording of application `app` into `sinks`. `recording_id` lets several
/// processes (or a bridge restarted) write into the same recording.
pub fn open(app: &'static str, recording_id: Option<&str>, sinks: &Sinks) -> Result<RecordingStream, ViewerError> {
    if !sinks.any() {
        return Err(ViewerError::Sink {
            what: "viewer".into(),
            reason: "no sink: give --viewer [URL], --save FILE.rrd or --spawn".into(),
        });
    }
    let mut out: Vec<Box<dyn LogSink>> = Vec::new();
    let mut url = sinks.connect.clone();
    if sinks.spawn {
        let info = rerun::spawn(&rerun::SpawnOptions::default()).map_err(|e| ViewerError::Sink {
            what: "--spawn".into(),
            reason: match e {
                rerun::SpawnError::ExecutableNotFoundInPath { .. } => {
                    format!("no `rerun` viewer on PATH; {INSTALL_HINT}")
                }
                other => other.to_string(),
            },
        })?;
        if url.is_none() {
            url = Some(format!("rerun+http://127.0.0.1:{}/proxy", info.port));
        }
    }
    if let Some(u) = &url {
        let uri: rerun::external::re_uri::ProxyUri = u.parse().map_err(|e| ViewerError::Sink {
            what: format!("--viewer {u}"),
            reason: format!("not a Rerun proxy URL (e.g. {DEFAULT_URL}): {e}"),
        })?;
        out.push(Box::new(GrpcSink::new(uri)));
    }
    if let Some(p) = &sinks.save {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| ViewerError::Sink {
                what: format!("--save {}", p.display()),
                reason: format!("cannot create {}: {e}", dir.display()),
            })?;
        }
        let f = FileSink::new(p.clone())
            .map_err(|e| ViewerError::Sink { what: format!("--save {}", p.display()), reason: e.to_string() })?;
        out.push(Box::new(f));
    }
    let mut builder = rerun::RecordingStreamBuilder::new(app);
    if let Some(id) = recording_id {
        builder = builder.recording_id(id.to_string());
    }
    let rec = builder.set_sinks(out)?;
    // Simulated time only: a replay and a live run look the same.
    rec.set_log_time_enabled(false);
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_sink_and_bad_urls_are_refused_with_the_reason() {
        let e = open("t", None, &Sinks::default()).unwrap_err().to_string();
        assert!(e.contains("no sink"), "{e}");
        let e =
            open("t", None, &Sinks { connect: Some("not a url".into()), ..Sinks::default() }).unwrap_err().to_string();
        assert!(e.contains("--viewer not a url") && e.contains(DEFAULT_URL), "{e}");
    }
}
