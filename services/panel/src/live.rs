//! The live console: a status line per arm redrawn every [`REFRESH`] on a terminal, the
//! log lines above them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::{ArmFigures, Board, line};

/// How often the status lines are redrawn.
pub const REFRESH: Duration = Duration::from_millis(250);

/// The status lines being drawn, if any: the log writer prints above them.
static ACTIVE: Mutex<Option<MultiProgress>> = Mutex::new(None);

/// The log writer of a process that may show a live console: a log line is written to
/// stderr above the status lines (they are cleared, the line written, they are redrawn),
/// or straight to stderr when there are none.
#[derive(Debug, Default, Clone, Copy)]
pub struct LogOut;

impl std::io::Write for LogOut {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let active = ACTIVE.lock().unwrap_or_else(PoisonError::into_inner).clone();
        match active {
            Some(mp) => mp.suspend(|| std::io::stderr().write_all(buf))?,
            None => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// The live console of a process; stopped (its lines cleared) by [`Live::finish`] or drop.
#[derive(Debug)]
pub struct Live {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Live {
    /// Draw `board` on stderr if `show` (the caller knows whether stderr is a terminal and
    /// the logs are for a person); otherwise do nothing.
    pub fn start(board: Arc<Board>, show: bool) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        if !show {
            return Self { stop, thread: None };
        }
        let mp = MultiProgress::new();
        *ACTIVE.lock().unwrap_or_else(PoisonError::into_inner) = Some(mp.clone());
        let flag = stop.clone();
        let thread = std::thread::Builder::new().name("panel".into()).spawn(move || draw(&board, &mp, &flag)).ok();
        Self { stop, thread }
    }

    /// Stop drawing and clear the status lines.
    pub fn finish(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
            *ACTIVE.lock().unwrap_or_else(PoisonError::into_inner) = None;
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop_now();
    }
}

fn draw(board: &Board, mp: &MultiProgress, stop: &AtomicBool) {
    let style = ProgressStyle::with_template("{wide_msg}").unwrap_or_else(|_| ProgressStyle::default_spinner());
    let mut bars: Vec<ProgressBar> = Vec::new();
    let mut prev: Vec<ArmFigures> = Vec::new();
    let mut taken = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        // Short naps: a stop is seen within 50 ms.
        let until = taken + REFRESH;
        while Instant::now() < until && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50).min(until.saturating_duration_since(Instant::now())));
        }
        let now = board.snapshot();
        let dt_s = taken.elapsed().as_secs_f64();
        taken = Instant::now();
        while bars.len() < now.len() {
            let b = mp.add(ProgressBar::new_spinner());
            b.set_style(style.clone());
            bars.push(b);
        }
        let width = now.iter().map(|(n, _)| n.chars().count()).max().unwrap_or(0);
        for (i, (name, f)) in now.iter().enumerate() {
            let before = prev.get(i).copied().unwrap_or_default();
            bars[i].set_message(line::status(name, width, &before, f, dt_s));
        }
        prev = now.into_iter().map(|(_, f)| f).collect();
    }
    for b in &bars {
        b.finish_and_clear();
    }
    let _ = mp.clear();
}
