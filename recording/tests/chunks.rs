//! Recordings that survive their recorder: what a file holds while it is being written (as
//! a killed recorder leaves it), and what the reader makes of a file cut at any byte.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::path::PathBuf;

use protocol::{Message, TargetKind, TaskTargetMsg};
use recording::{End, McapRecorder, Strictness, WriteOptions};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("veer-recording-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("r.mcap")
}

fn target(i: u64) -> Vec<u8> {
    protocol::encode(&TaskTargetMsg::new(
        i,
        TargetKind::Joint { q_rad: vec![0.1 * i as f64; 7], qd_rad_s: vec![0.0; 7] },
    ))
}

const KEY: &str = "veer/lab/arm/left/target";
const MS: u64 = 1_000_000;

/// A message every 10 ms for 3.5 s with the default 1 s chunks: at any moment the file on
/// disk holds every message of the closed chunks, so a recorder killed then loses at most
/// the last second.
#[test]
fn a_file_being_written_holds_every_closed_chunk() {
    let path = tmp("live");
    let mut w = McapRecorder::create_with(&path, WriteOptions::default()).unwrap();
    let t0 = 1_700_000_000_000 * MS;
    for i in 0..350u64 {
        let at = t0 + i * 10 * MS;
        w.write(KEY, TaskTargetMsg::TYPE_NAME, at, i, &target(i)).unwrap();
        if i % 25 == 24 {
            // What a kill now would leave: the bytes on disk, read as they are.
            let bytes = std::fs::read(&path).unwrap();
            let scan = recording::scan_bytes(&path, &bytes).unwrap();
            assert!(!scan.end.is_complete(), "message {i}: an unfinished file has no end");
            let back = scan.messages.len() as u64;
            // Chunks close when a message comes 1 s or more after the chunk's first: the
            // messages before the last multiple of 100 are on disk.
            assert_eq!(back, i / 100 * 100, "message {i}: {back} back");
            assert!(i + 1 - back <= 100, "message {i}: {} lost, more than 1 s", i + 1 - back);
        }
    }
    assert_eq!(w.chunks_closed(), 3);
    // A quiet cell: no message for a second closes the open chunk too.
    w.tick(t0 + 349 * 10 * MS + 500 * MS).unwrap();
    assert_eq!(w.chunks_closed(), 3, "half a second is not a chunk period");
    w.tick(t0 + 4000 * MS).unwrap();
    assert_eq!(w.chunks_closed(), 4);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(recording::scan_bytes(&path, &bytes).unwrap().messages.len(), 350, "every message is on disk");
    w.finish().unwrap();
    let r = recording::read(&path, Strictness::Strict).unwrap();
    assert_eq!(r.messages.len(), 350);
    assert!(r.end.is_complete());
    assert!((r.span_s() - 3.49).abs() < 1e-9, "{}", r.span_s());
}

/// Cut a finished file at every byte: the reader never fails past the magic, gives back a
/// prefix of the messages (more the later the cut), says the end is missing, and `--strict`
/// refuses; the whole file reads complete.
#[test]
fn a_file_cut_anywhere_gives_back_its_complete_chunks() {
    let path = tmp("cut");
    let mut w =
        McapRecorder::create_with(&path, WriteOptions { chunk_period_s: 0.05, sync: false, ..Default::default() })
            .unwrap();
    for i in 0..40u64 {
        w.write(KEY, TaskTargetMsg::TYPE_NAME, i * 10 * MS, i, &target(i)).unwrap();
    }
    w.finish().unwrap();
    let whole = std::fs::read(&path).unwrap();
    let all = recording::read_bytes(&path, &whole, Strictness::Strict).unwrap();
    assert_eq!(all.messages.len(), 40);
    let mut last = 0;
    let mut counts = std::collections::BTreeSet::new();
    for cut in 8..whole.len() {
        let got = recording::read_bytes(&path, &whole[..cut], Strictness::Recover)
            .unwrap_or_else(|e| panic!("cut at {cut} of {}: {e}", whole.len()));
        assert!(matches!(got.end, End::CutShort { .. }), "cut at {cut}: {:?}", got.end);
        let n = got.messages.len();
        assert!(n >= last, "cut at {cut}: {n} messages, {last} at an earlier cut");
        assert_eq!(got.messages[..], all.messages[..n], "cut at {cut}: not a prefix");
        last = n;
        counts.insert(n);
        let e = recording::read_bytes(&path, &whole[..cut], Strictness::Strict).unwrap_err().to_string();
        assert!(e.contains("cut short") && e.contains(&format!("{n} messages")), "{e}");
    }
    assert_eq!(last, 40, "a file cut in its summary still has every message");
    // Chunks of 0.05 s hold 5 messages each: every whole chunk comes back, and a chunk cut
    // short is lost whole (its CRC cannot be checked): the counts are the multiples of 5.
    assert_eq!(counts, (0..=40).step_by(5).collect(), "{counts:?}");
    // Shorter than the magic: not MCAP at all.
    let e = recording::scan_bytes(&path, &whole[..4]).unwrap_err().to_string();
    assert!(e.contains("not a readable MCAP file"), "{e}");
}
