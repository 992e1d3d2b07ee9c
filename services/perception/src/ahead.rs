//! A recorded frame decoded ahead of its time, on a thread of its own — as a device's own
//! thread decodes its frames before they are taken ([`crate::live`]): once a folder's or a
//! recording's frame is taken, the next one is read and decoded while the cell waits for
//! it, so the state that takes it finds it ready and perception's answer to that state
//! is the pipeline's work only (a 640 × 480 JPEG costs 0.8–1.8 ms to decode here;
//! BENCHMARKS.md, "Frame-to-command latency"). A frame decodes to the same pixels either
//! way; one whose decode was not started (frames overtaken, the first) is decoded where
//! it is taken.

use std::sync::mpsc;

use crate::frame_source::Frame;

/// Reading and decoding one frame.
pub(crate) type Job = Box<dyn FnOnce() -> Result<Frame, String> + Send>;

/// The decoding thread (started with the first job) and the frame in flight on it.
#[derive(Default)]
pub(crate) struct Ahead {
    worker: Option<Worker>,
    /// The key of the frame being decoded, if any.
    pending: Option<usize>,
}

struct Worker {
    jobs: mpsc::Sender<Job>,
    done: mpsc::Receiver<Result<Frame, String>>,
}

impl std::fmt::Debug for Ahead {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ahead").field("pending", &self.pending).finish_non_exhaustive()
    }
}

/// A copy decodes on a thread of its own.
impl Clone for Ahead {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Ahead {
    /// Decode frame `key` with `job` on the thread. One frame is in flight at a time: one
    /// started before and not taken is waited for and dropped first.
    pub(crate) fn start(&mut self, key: usize, job: Job) {
        let _ = self.finish();
        let worker = self.worker.get_or_insert_with(|| {
            let (jobs, todo) = mpsc::channel::<Job>();
            let (results, done) = mpsc::channel();
            // The thread ends when this side is dropped (its queue closes).
            let spawned = std::thread::Builder::new().name("frames-ahead".into()).spawn(move || {
                for job in todo {
                    if results.send(job()).is_err() {
                        return;
                    }
                }
            });
            if let Err(e) = spawned {
                tracing::warn!("no thread to decode frames ahead ({e}): each is decoded when taken");
            }
            Worker { jobs, done }
        });
        match worker.jobs.send(job) {
            Ok(()) => self.pending = Some(key),
            // No thread: the frame is decoded when taken.
            Err(_) => self.pending = None,
        }
    }

    /// Frame `key` decoded, waited for if still in flight; `None` when its decode was not
    /// started (the caller decodes it).
    pub(crate) fn take(&mut self, key: usize) -> Option<Result<Frame, String>> {
        if self.pending == Some(key) { self.finish() } else { None }
    }

    /// The frame in flight, waited for.
    fn finish(&mut self) -> Option<Result<Frame, String>> {
        self.pending.take()?;
        let got = self.worker.as_ref()?.done.recv();
        got.ok().or_else(|| Some(Err("the thread decoding frames ahead ended".into())))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design
    use super::*;
    use vision::DepthFrame;

    fn frame(mm: u16) -> Job {
        Box::new(move || Ok(Frame::Depth(DepthFrame::new(1, 1, vec![mm]).map_err(|e| e.to_string())?)))
    }

    fn mm(f: Option<Result<Frame, String>>) -> Option<u16> {
        match f {
            Some(Ok(Frame::Depth(d))) => Some(d.mm[0]),
            _ => None,
        }
    }

    #[test]
    fn the_frame_started_is_the_one_taken_and_others_are_left_to_the_caller() {
        let mut a = Ahead::default();
        assert!(a.take(0).is_none(), "nothing started");
        a.start(1, frame(11));
        assert_eq!(mm(a.take(1)), Some(11));
        assert!(a.take(1).is_none(), "taken once");
        // Overtaken: frame 2 was started, frame 3 is wanted; then 4 starts after 2 in flight.
        a.start(2, frame(12));
        assert!(a.take(3).is_none());
        a.start(4, frame(14));
        assert_eq!(mm(a.take(4)), Some(14));
        // An error is the frame's.
        a.start(5, Box::new(|| Err("bad file".into())));
        assert_eq!(a.take(5).map(|r| r.err()), Some(Some("bad file".to_string())));
        // A copy is idle.
        a.start(6, frame(16));
        assert!(a.clone().take(6).is_none());
        assert_eq!(mm(a.take(6)), Some(16));
    }
}
