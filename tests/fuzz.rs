//! Hostile input, by the million (issue 25, point 3): every decoder that reads bytes from
//! outside — the postcard messages of every topic and batch, skeleton-json lines, BVH, MCAP
//! recordings and the camera frames in them, Foxglove Protobuf images, PNG / JPEG / 16-bit
//! depth frames, calibration and scenario TOML, URDF, Zenoh JSON5 and the parameters' JSON
//! changes — gets seeded mutations of valid inputs and random bytes, and must, for each:
//!
//! - not panic;
//! - allocate no more than a bound proportional to the input (`k × len + c` bytes live at
//!   the peak, per decoder: a length prefix of 2⁶⁴ must not be trusted);
//! - refuse with a clear error (a non-empty message), and accept nothing non-finite where a
//!   decoder promises finite values.
//!
//! A test binary without libtest's harness: `cargo test --test fuzz` runs a short budget
//! (`--budget-s`, 40 s by default, shared by the decoders, as CI runs it);
//! `cargo test --release --test fuzz -- --cases 1000000` runs 10⁶ cases per decoder (the
//! budget then only bounds a run gone wrong: give `--budget-s 0` for none). `--only NAME`
//! picks decoders by name, `--seed N` another sequence of cases, `--case I` one case. The
//! inputs that crashed a decoder and were fixed stay here as regressions, run first every
//! time ([`regressions`]). A failing input is written to `target/fuzz-failures/`.

// The counting allocator is the one place that needs `unsafe` (GlobalAlloc is an unsafe
// trait); it only forwards to the system allocator.
#![allow(unsafe_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use protocol::*;

// ---------------------------------------------------------------------------------------
// The allocator: live bytes and their peak, and a hard cap that names the case before the
// process aborts (an allocation that large would take the machine's memory).

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The decoder and case running, for the message of the hard cap.
static RUNNING: AtomicUsize = AtomicUsize::new(usize::MAX);
/// No single allocation may be larger (bytes).
const HARD_CAP: usize = 1 << 30;

fn grew(size: usize) {
    let live = LIVE.fetch_add(size, Ordering::Relaxed) + size;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

fn cap(size: usize) {
    if size > HARD_CAP {
        // Nothing may allocate here: a message from the stack, then the abort that follows
        // the null pointer.
        let mut buf = [0u8; 96];
        let text = b"fuzz: an allocation over 1 GiB was asked for; case (decoder * 2^32 + case): ";
        let mut n = 0;
        for &b in text.iter().take(buf.len()) {
            buf[n] = b;
            n += 1;
        }
        let mut digits = [0u8; 20];
        let mut v = RUNNING.load(Ordering::Relaxed);
        let mut d = 0;
        loop {
            digits[d] = b'0' + (v % 10) as u8;
            v /= 10;
            d += 1;
            if v == 0 || d == digits.len() {
                break;
            }
        }
        while d > 0 && n < buf.len() - 1 {
            d -= 1;
            buf[n] = digits[d];
            n += 1;
        }
        buf[n] = b'\n';
        let _ = std::io::Write::write_all(&mut std::io::stderr(), &buf[..=n]);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > HARD_CAP {
            cap(layout.size());
            return std::ptr::null_mut();
        }
        grew(layout.size());
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > HARD_CAP {
            cap(new_size);
            return std::ptr::null_mut();
        }
        if new_size > layout.size() {
            grew(new_size - layout.size());
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

// ---------------------------------------------------------------------------------------
// Cases: a seeded generator and the mutations.

/// The cases' stream ([`vision::SplitMix64`], its state the seed): the same cases for the
/// same seed, on every machine.
struct Rng(vision::SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(vision::SplitMix64::from_state(seed))
    }
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    fn below(&mut self, n: usize) -> usize {
        self.0.below(n)
    }
    fn chance(&mut self, per_mille: u64) -> bool {
        self.next() % 1000 < per_mille
    }
}

/// Bytes that break parsers: boundaries of integers, varints of 2⁶⁴ − 1, NaN and infinite
/// floats, markers.
const INTERESTING: [&[u8]; 14] = [
    &[0x00],
    &[0xFF],
    &[0x7F],
    &[0x80],
    &[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x01],
    &[0xFF, 0xFF, 0xFF, 0xFF, 0x0F],
    &[0xFF, 0xFF, 0xFF, 0xFF],
    &[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x7F],
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF8, 0x7F],
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF0, 0x7F],
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF0, 0xFF],
    &[0x00, 0x00, 0xC0, 0x7F],
    &[0xFF, 0xD8, 0xFF, 0xC0],
    &[0x89, b'P', b'N', b'G'],
];

/// Words that break text formats.
const WORDS: [&str; 22] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "-1",
    "0",
    "-0",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999999",
    "\"\"",
    "[]",
    "{}",
    "true",
    "null",
    "\u{0}",
    "\u{FEFF}",
    "é",
    "1.5",
];

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>], text: bool) -> Vec<u8> {
    if seeds.is_empty() || rng.chance(60) {
        let big = rng.chance(100);
        let n = rng.below(if big { 4096 } else { 96 });
        return (0..n).map(|_| rng.next() as u8).collect();
    }
    let mut v = seeds[rng.below(seeds.len())].clone();
    let many = rng.chance(200);
    let ops = 1 + rng.below(if many { 24 } else { 6 });
    for _ in 0..ops {
        let len = v.len();
        let at = rng.below(len + 1);
        match rng.below(if text { 12 } else { 10 }) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            2 => {
                let s = INTERESTING[rng.below(INTERESTING.len())];
                if rng.chance(500) && at + s.len() <= len {
                    v[at..at + s.len()].copy_from_slice(s);
                } else {
                    v.splice(at..at, s.iter().copied());
                }
            }
            3 if len > 0 => {
                let n = 1 + rng.below((len - at.min(len - 1)).min(64));
                let end = (at + n).min(len);
                v.drain(at.min(len)..end);
            }
            4 if len > 0 => {
                let from = rng.below(len);
                let n = 1 + rng.below((len - from).min(256));
                let chunk: Vec<u8> = v[from..from + n].to_vec();
                let many = rng.chance(100);
                let times = 1 + rng.below(if many { 64 } else { 3 });
                for _ in 0..times {
                    v.splice(at..at, chunk.iter().copied());
                }
            }
            5 => v.truncate(at),
            6 => {
                let n = rng.below(16);
                v.splice(at..at, (0..n).map(|_| rng.next() as u8));
            }
            7 => {
                // The tail of another seed spliced in.
                let other = &seeds[rng.below(seeds.len())];
                let from = rng.below(other.len() + 1);
                v.truncate(at);
                v.extend_from_slice(&other[from..]);
            }
            8 if len >= 8 => {
                // A little-endian u32/u64 set to an extreme (sizes in binary headers).
                let i = rng.below(len - 7);
                let x: u64 = [0, 1, u64::from(u32::MAX), u64::MAX, 1 << 31, 1 << 40][rng.below(6)];
                let w = if rng.chance(500) { 4 } else { 8 };
                v[i..i + w].copy_from_slice(&x.to_le_bytes()[..w]);
            }
            9 if len > 0 => {
                let i = rng.below(len);
                v[i] = v[i].wrapping_add(1 + rng.below(3) as u8);
            }
            10 => {
                // A number or word replaced.
                let word = WORDS[rng.below(WORDS.len())].as_bytes();
                let start = (at..len).find(|&i| v[i].is_ascii_digit()).unwrap_or(at);
                let end = (start..len).find(|&i| !(v[i].is_ascii_digit() || v[i] == b'.')).unwrap_or(len);
                v.splice(start..end, word.iter().copied());
            }
            11 => {
                // Nesting.
                let open = [b"[".as_slice(), b"{", b"<a>", b"[[a]]\n", b"JOINT x {\n"][rng.below(5)];
                let deep = rng.chance(100);
                let n = rng.below(if deep { 5000 } else { 40 });
                let ins: Vec<u8> = open.iter().copied().cycle().take(open.len() * n).collect();
                v.splice(at..at, ins);
            }
            _ => {}
        }
    }
    v
}

// ---------------------------------------------------------------------------------------
// Decoders.

/// What a decoder made of an input.
enum Outcome {
    /// Accepted (and what it promises holds).
    Accepted,
    /// Refused, with the message a user would see.
    Refused(String),
    /// Accepted something it must not (a NaN, say).
    Bug(String),
}

fn refused<E: std::fmt::Display>(e: E) -> Outcome {
    Outcome::Refused(e.to_string())
}

/// A decoder under test: input bytes in, its outcome out.
type Run = Box<dyn Fn(&[u8]) -> Outcome>;

struct Decoder {
    name: &'static str,
    seeds: Vec<Vec<u8>>,
    text: bool,
    /// Bytes live at the peak may be at most `k × len + c`.
    k: usize,
    c: usize,
    run: Run,
    /// A known failure not fixed yet: the decoder runs only when `--only` names it, and the
    /// run says so.
    open: Option<&'static str>,
}

fn text(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

fn finite(xs: impl IntoIterator<Item = f64>) -> bool {
    xs.into_iter().all(f64::is_finite)
}

/// A postcard message decoder and its seeds.
fn postcard<M: Message + Clone + 'static>(seeds: Vec<M>) -> Decoder {
    Decoder {
        open: None,
        name: M::TYPE_NAME,
        seeds: seeds.iter().map(|m| encode(m)).collect(),
        text: false,
        // Decoded before validated: a 1-byte element can be 8–100 bytes in memory, and serde
        // preallocates at most 1 MiB on a length it cannot trust.
        k: 256,
        c: 2 << 20,
        run: Box::new(|b| match decode::<M>(b) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    }
}

fn state(seq: u64) -> ArmState {
    ArmState {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: seq * 2_500_000,
        q_rad: vec![0.1, -0.2, 0.3, 0.4, 0.0, 0.5, -0.6],
        qd_rad_s: vec![0.0; 7],
        tau_nm: vec![1.0; 7],
        bumpers: vec![[false, true]; 7],
        contact_points_m: vec![[0.1, 0.2, 0.3]; 7],
        held: false,
    }
}

fn command(seq: u64) -> ArmCommand {
    ArmCommand {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: seq * 2_500_000,
        mode: CommandMode::Torque,
        values: vec![0.5; 7],
    }
}

fn status(seq: u64) -> ControllerStatus {
    let point = |avoided| CriticalPointMsg {
        link: 2,
        avoided,
        distance_m: 0.05,
        point_robot_m: [0.1, 0.0, 0.3],
        point_other_m: [0.2, 0.0, 0.3],
        activation: 0.5,
        alpha_h: 0.1,
        virtual_force_n: [1.0, 0.0, 0.0],
    };
    ControllerStatus {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: seq,
        method: Method::Vf,
        params_rev: 1,
        critical: vec![
            point(Avoided::Obstacle { id: 300 }),
            point(Avoided::ArmLink { arm: 0, link: 4 }),
            point(Avoided::Bumper { side: 1 }),
        ],
        min_distance_m: 0.05,
        tracking_error: 0.001,
        aborted: false,
        stale_perception: false,
        compute_time_ns: 7000,
        dropped: vec![],
        obstacles: 2,
        obstacles_stamp_ns: 9,
        solver_failures: 0,
    }
}

fn target(stamp: u64) -> TaskTargetMsg {
    TaskTargetMsg::new(stamp, TargetKind::Cartesian { x_m: [0.4, 0.1, 0.5], xd_m_s: [0.0; 3], xdd_m_s2: [0.0; 3] })
}

fn contacts(stamp: u64) -> Contacts {
    Contacts {
        version: SCHEMA_VERSION,
        stamp_ns: stamp,
        contacts: vec![ContactMsg { arm: 0, link: 3, point_m: [0.1, 0.2, 0.3], force_n: [0.0, 0.0, 5.0] }],
        sensor_force_n: [0.0, 0.0, 5.0],
    }
}

fn obstacles() -> Vec<ObstacleSet> {
    let o = |id, shape| ObstacleMsg {
        id,
        shape,
        position_m: [0.3, -0.2, 0.1],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        velocity_m_s: [0.01, 0.0, 0.0],
    };
    vec![
        ObstacleSet::new(5, "scenario", vec![o(1, ShapeMsg::Sphere { radius_m: 0.05 })]),
        ObstacleSet::new(
            7,
            "camera",
            vec![
                o(2, ShapeMsg::Capsule { half_length_m: 0.2, radius_m: 0.04 }),
                o(3, ShapeMsg::Box { half_extents_m: [0.1, 0.2, 0.3] }),
                o(4, ShapeMsg::Hull { points_m: vec![[0.0; 3], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]] }),
            ],
        ),
    ]
}

fn skeleton() -> Skeleton {
    let joints = BodyJoint::ALL
        .iter()
        .enumerate()
        .map(|(i, &joint)| SkeletonJoint { joint, position_m: [0.1 * i as f64, 0.2, 1.0], confidence: 0.9 })
        .collect();
    Skeleton::new(5, "bvh", 1, joints)
}

/// A small colour frame as PNG and JPEG, and a depth frame as a 16-bit PNG.
fn frames() -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let img = image::RgbImage::from_fn(16, 12, |x, y| image::Rgb([(x * 15) as u8, (y * 20) as u8, 128]));
    let depth = vision::DepthFrame::new(8, 6, (0..48).map(|i| 500 + i * 10).collect()).unwrap();
    (
        vision::frame::encode_png(&img).unwrap(),
        vision::frame::encode_jpeg(&img, 80).unwrap(),
        vision::frame::encode_depth(&depth).unwrap(),
    )
}

fn images() -> Vec<CameraImage> {
    let (png, jpeg, depth) = frames();
    vec![
        CameraImage::new(1, "table", ImageEncoding::Jpeg, [16, 12], jpeg),
        CameraImage::new(2, "table", ImageEncoding::Png, [16, 12], png),
        CameraImage::new(3, "depth", ImageEncoding::Png, [8, 6], depth),
        CameraImage::new(4, "table", ImageEncoding::Rgb8, [2, 2], vec![7; 12]),
        CameraImage::new(5, "depth", ImageEncoding::Mono16, [2, 2], vec![1; 8]),
    ]
}

fn detections() -> CameraDetections {
    CameraDetections {
        version: SCHEMA_VERSION,
        stamp_ns: 3,
        camera: "table".into(),
        blobs: vec![BlobMsg {
            class: "red".into(),
            id: Some(4),
            centroid_px: [3.5, 4.5],
            bounds_px: [1, 2, 5, 6],
            area_px: 12,
        }],
        cloud_m: vec![[0.1, 0.2, 0.3], [0.2, 0.2, 0.3]],
        labels: vec![PointLabel::Robot, PointLabel::Obstacle(7)],
        frames: 10,
        dropped: 1,
        last_drop: "corrupt".into(),
    }
}

/// A veer recording of a few messages of every kind, in two chunks, as bytes.
fn recording_bytes(dir: &Path) -> Vec<u8> {
    let path = dir.join("seed.mcap");
    let mut w =
        recording::McapRecorder::create_with(&path, recording::WriteOptions { sync: false, ..Default::default() })
            .unwrap();
    let cell = "veer/lab";
    let put = |w: &mut recording::McapRecorder, key: &str, t: &'static str, at: u64, bytes: Vec<u8>| {
        w.write(&format!("{cell}/{key}"), t, at, at, &bytes).unwrap();
    };
    for i in 0..3u64 {
        put(&mut w, "arm/a/state", ArmState::TYPE_NAME, i * 1_000, encode(&state(i)));
        put(&mut w, "arm/a/command", ArmCommand::TYPE_NAME, i * 1_000 + 1, encode(&command(i)));
    }
    w.close_chunk().unwrap();
    put(&mut w, "arm/a/status", ControllerStatus::TYPE_NAME, 5_000, encode(&status(1)));
    put(&mut w, "perception/obstacles", ObstacleSet::TYPE_NAME, 6_000, encode(&obstacles()[1]));
    put(&mut w, "perception/camera/image", CameraImage::TYPE_NAME, 7_000, encode(&images()[0]));
    put(&mut w, "perception/camera/image", CameraImage::TYPE_NAME, 8_000, encode(&images()[3]));
    w.finish().unwrap();
    std::fs::read(&path).unwrap()
}

/// A veer recording as another writer may make it: uncompressed chunks without CRCs, so
/// that mutations reach the records inside the chunks (an LZ4 chunk with a CRC mostly stops
/// at the CRC).
fn plain_recording_bytes() -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .calculate_chunk_crcs(false)
        .chunk_size(Some(256))
        .create(&mut out)
        .unwrap();
    let meta =
        std::collections::BTreeMap::from([(recording::VERSION_KEY.to_string(), protocol::SCHEMA_VERSION.to_string())]);
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, key: &str, t: &str, bytes: Vec<u8>| {
        let s = w.add_schema(t, recording::SCHEMA_ENCODING, b"").unwrap();
        let c = w.add_channel(s, &format!("veer/lab/{key}"), recording::MESSAGE_ENCODING, &meta).unwrap();
        seq += 1;
        let h = mcap::records::MessageHeader { channel_id: c, sequence: seq, log_time: seq.into(), publish_time: 0 };
        w.write_to_known_channel(&h, &bytes).unwrap();
    };
    for i in 0..3u64 {
        put(&mut w, "arm/a/state", ArmState::TYPE_NAME, encode(&state(i)));
        put(&mut w, "arm/a/command", ArmCommand::TYPE_NAME, encode(&command(i)));
    }
    put(&mut w, "perception/obstacles", ObstacleSet::TYPE_NAME, encode(&obstacles()[1]));
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

/// The CMU capture's hierarchy with its first two frames.
fn bvh_seed() -> Vec<u8> {
    let text = std::fs::read_to_string(common_repo().join("data/mocap/cmu_131_01_scaled.bvh")).unwrap();
    let mut out = String::new();
    let mut frames = 0;
    let mut in_motion = false;
    for line in text.lines() {
        if in_motion {
            if line.starts_with("Frames:") {
                out.push_str("Frames: 2\n");
                continue;
            }
            if line.starts_with("Frame Time:") {
                out.push_str(line);
                out.push('\n');
                continue;
            }
            frames += 1;
            if frames > 2 {
                break;
            }
        }
        if line.trim() == "MOTION" {
            in_motion = true;
        }
        out.push_str(line);
        out.push('\n');
    }
    out.into_bytes()
}

fn common_repo() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const SMALL_BVH: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n JOINT LeftUpLeg\n {\n  OFFSET 0.1 -0.1 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 -0.4 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.033333\n0 0.9 0 0 0 0 10 0 0\n0.1 0.9 0 5 0 0 12 0 0\n";

const CALIBRATION: &str = "homography = [[0.001, 0.0, -0.3], [0.0, 0.001, -0.2], [0.0, 0.0, 1.0]]\ntable_z_m = 0.0\nimage_size_px = [640, 480]\nreprojection_rms_px = 0.1\nreprojection_max_px = 0.2\ntable_rms_m = 0.0001\npoints = 4\n";

const CALIBRATION_INPUT: &str = "table_z_m = 0.02\nimage_size_px = [640, 480]\n[[points]]\npixel_px = [100.0, 80.0]\ntable_m = [0.2, -0.3]\n[[points]]\nmarker = \"red\"\ntable_m = [0.6, -0.3]\n[[points]]\npixel_px = [540.0, 400.0]\ntable_m = [0.6, 0.3]\n[[points]]\npixel_px = [100.0, 400.0]\ntable_m = [0.2, 0.3]\n";

const SKELETON_LINES: [&str; 3] = [
    r#"{"stamp_s": 12.25, "person": 0, "source": "kinect", "joints": {"ShoulderLeft": [0.1, 1.4, 2.0, 0.9], "ElbowLeft": [0.15, 1.2, 2.0], "HipLeft": [0.1, 0.9, 2.0], "HipRight": [-0.1, 0.9, 2.0]}}"#,
    r#"{"person": 3, "source": "mediapipe", "joints": {"left_shoulder": [0.2, 1.4, 2.0, 0.5], "right_shoulder": [-0.2, 1.4, 2.0, 0.5], "left_wrist": [0.3, 1.0, 1.9]}}"#,
    r#"{"joints": {"head": [0, 1.7, 0]}}"#,
];

fn decoders(dir: &Path) -> Vec<Decoder> {
    let mut d = vec![
        postcard(obstacles()),
        postcard(vec![skeleton()]),
        postcard(vec![
            target(3),
            TaskTargetMsg::new(4, TargetKind::Joint { q_rad: vec![0.1; 7], qd_rad_s: vec![0.0; 7] }),
        ]),
        postcard(vec![state(1), state(2)]),
        postcard(vec![command(1)]),
        postcard(vec![status(1)]),
        postcard(vec![contacts(1)]),
        postcard(images()),
        postcard(vec![detections()]),
        postcard(vec![Batch::new(vec![state(1), state(2), state(3)])]),
        postcard(vec![Batch::new(vec![command(1), command(2)])]),
        postcard(vec![Batch::new(vec![status(1)])]),
        postcard(vec![Batch::new(vec![target(1), target(2)])]),
        postcard(vec![Batch::new(vec![contacts(1)])]),
    ];
    // The recorder's and the replay's check of bytes against a type named at run time.
    d.push(Decoder {
        open: None,
        name: "protocol::any::check_named",
        seeds: protocol::any::TYPE_NAMES
            .iter()
            .zip([
                encode(&obstacles()[0]),
                encode(&skeleton()),
                encode(&target(1)),
                encode(&state(1)),
                encode(&command(1)),
                encode(&status(1)),
                encode(&contacts(1)),
                encode(&images()[1]),
                encode(&detections()),
            ])
            .map(|(t, b)| [&[t.len() as u8], t.as_bytes(), &b].concat())
            .collect(),
        text: false,
        k: 256,
        c: 2 << 20,
        run: Box::new(|b| {
            let (name, rest) = match b.split_first() {
                Some((&n, rest)) if rest.len() >= n as usize => {
                    (text(&rest[..n as usize]).into_owned(), &rest[n as usize..])
                }
                _ => return Outcome::Refused("no type name".into()),
            };
            match protocol::any::check_named(&name, rest) {
                Ok(_) => Outcome::Accepted,
                Err(e) => refused(e),
            }
        }),
    });
    let fox: Vec<Vec<u8>> = images()
        .iter()
        .map(|img| {
            let (schema, pb) = foxglove::encode_image(img);
            [&[u8::from(schema == foxglove::RAW_IMAGE)][..], &pb].concat()
        })
        .collect();
    d.push(Decoder {
        open: None,
        name: "protocol::foxglove::decode_image",
        seeds: fox,
        text: false,
        k: 64,
        c: 1 << 20,
        run: Box::new(|b| {
            let Some((&which, pb)) = b.split_first() else { return Outcome::Refused("empty".into()) };
            let schema = if which & 1 == 1 { foxglove::RAW_IMAGE } else { foxglove::COMPRESSED_IMAGE };
            match foxglove::decode_image(schema, pb) {
                Ok(_) => Outcome::Accepted,
                Err(e) => refused(e),
            }
        }),
    });
    let (png, jpeg, depth) = frames();
    // Decoding takes at most PIXELS_PER_BYTE px per byte of input, at 16-bit RGBA and the
    // RGB8 copy beside it: 1024 × (8 + 3 + working memory).
    d.push(Decoder {
        open: None,
        name: "vision::frame::decode_color",
        seeds: vec![png.clone(), jpeg.clone(), depth.clone()],
        text: false,
        k: 1024 * 24,
        c: 4 << 20,
        run: Box::new(|b| match vision::frame::decode_color("frame", b) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "vision::frame::decode_depth",
        seeds: vec![depth],
        text: false,
        k: 1024 * 24,
        c: 4 << 20,
        run: Box::new(|b| match vision::frame::decode_depth("frame", b) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    let mcap = recording_bytes(dir);
    let cut = mcap[..mcap.len() * 2 / 3].to_vec();
    let plain = plain_recording_bytes();
    d.push(Decoder {
        open: None,
        name: "recording::read_bytes",
        seeds: vec![mcap.clone(), cut.clone(), plain.clone()],
        text: false,
        // The file in memory, its chunks decompressed (all of them together at most 1024 × the
        // file + 64 MiB: recording::records), the messages checked.
        k: 1024,
        c: 68 << 20,
        run: Box::new(|b| match recording::read_bytes(Path::new("fuzz.mcap"), b, recording::Strictness::Recover) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "recording::scan_bytes (camera frames)",
        seeds: vec![mcap, cut, plain],
        text: false,
        k: 1024,
        c: 68 << 20,
        run: Box::new(|b| match recording::scan_bytes(Path::new("fuzz.mcap"), b) {
            Ok(scan) => {
                for m in &scan.messages {
                    if let Some(Err(e)) = recording::read::camera_image(m)
                        && e.is_empty()
                    {
                        return Outcome::Bug("a frame refused without a reason".into());
                    }
                }
                Outcome::Accepted
            }
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "human::json::parse_line (skeleton-json)",
        seeds: SKELETON_LINES.iter().map(|l| l.as_bytes().to_vec()).collect(),
        text: true,
        k: 64,
        c: 1 << 20,
        run: Box::new(|b| match human::json::parse_line(&text(b), &human::Placement::default()) {
            Ok(f) => {
                if f.joints.iter().all(|j| finite(j.position_m) && j.confidence.is_finite()) {
                    Outcome::Accepted
                } else {
                    Outcome::Bug(format!("a non-finite joint accepted: {:?}", f.joints))
                }
            }
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "human::bvh::Bvh::parse",
        seeds: vec![bvh_seed(), SMALL_BVH.as_bytes().to_vec()],
        text: true,
        k: 64,
        c: 1 << 20,
        run: Box::new(|b| match human::bvh::Bvh::parse(&text(b)) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "vision::Calibration::from_toml_str",
        seeds: vec![CALIBRATION.as_bytes().to_vec()],
        text: true,
        // The TOML parser keeps ~170 bytes per byte of input at its peak.
        k: 256,
        c: 1 << 20,
        run: Box::new(|b| match vision::Calibration::from_toml_str(&text(b), "cal.toml") {
            Ok(c) => {
                let m: [[f64; 3]; 3] = c.homography.into();
                if finite(m.into_iter().flatten()) && c.table_z_m.is_finite() {
                    Outcome::Accepted
                } else {
                    Outcome::Bug("a non-finite calibration accepted".into())
                }
            }
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "vision::CalibrationInput::from_toml_str",
        seeds: vec![CALIBRATION_INPUT.as_bytes().to_vec()],
        text: true,
        k: 256,
        c: 1 << 20,
        run: Box::new(|b| match vision::CalibrationInput::from_toml_str(&text(b), "points.toml") {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    let scenarios: Vec<Vec<u8>> = ["fig4a-ex", "fig12-vf", "dual-lwr-self-collision", "fig15-camera", "lwr-person"]
        .iter()
        .map(|n| std::fs::read(common_repo().join(format!("scenarios/{n}.toml"))).unwrap())
        .collect();
    d.push(Decoder {
        open: None,
        name: "scenario::Scenario::from_toml",
        seeds: scenarios,
        text: true,
        k: 256,
        c: 4 << 20,
        run: Box::new(|b| match scenario::Scenario::from_toml(&text(b), "fuzz.toml") {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    let urdf: Vec<Vec<u8>> = ["lab-arm", "lwr"]
        .iter()
        .map(|n| sim::urdf::to_urdf_string(&sim::robots::builtin(n).unwrap()).unwrap().into_bytes())
        .collect();
    d.push(Decoder {
        open: None,
        name: "sim::urdf::from_urdf_str",
        seeds: urdf,
        text: true,
        k: 256,
        c: 4 << 20,
        run: Box::new(|b| match sim::urdf::from_urdf_str(&text(b)) {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    // The secured cell's templates filled in as `veer certs` does, and a plain client's.
    let mut json5: Vec<Vec<u8>> = ["router.json5", "service.json5"]
        .iter()
        .map(|n| {
            let t = std::fs::read_to_string(common_repo().join("config/secure").join(n)).unwrap();
            [("${CELL}", "lab"), ("${DIR}", "/tmp/cell"), ("${ROUTER}", "quic/127.0.0.1:7447"), ("${SERVICE}", "sim")]
                .into_iter()
                .chain([("${PASSWORD}", "x"), ("${LISTEN}", "quic/0.0.0.0:7447")])
                .fold(t, |t, (k, v)| t.replace(k, v))
                .into_bytes()
        })
        .collect();
    json5.push(br#"{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7447"] }, scouting: { multicast: { enabled: false } } }"#.to_vec());
    d.push(Decoder {
        open: None,
        name: "bus::zenoh_config_from_json5",
        seeds: json5,
        text: true,
        k: 1024,
        c: 8 << 20,
        run: Box::new(|b| match bus::zenoh_config_from_json5(&text(b), "zenoh.json5") {
            Ok(_) => Outcome::Accepted,
            Err(e) => refused(e),
        }),
    });
    d.push(Decoder {
        open: None,
        name: "bus::apply_change (controller parameters)",
        seeds: vec![
            br#"{"d_m_m": 0.15}"#.to_vec(),
            br#"{"method": "ap", "d_i_m": 0.35, "v0_m_s": 0.2}"#.to_vec(),
            br#"{"abort_horizon_s": null, "order": 3, "task_space": "position"}"#.to_vec(),
        ],
        text: true,
        k: 256,
        c: 1 << 20,
        run: Box::new(|b| {
            let validate = |p: &avoidance::ControllerParams| p.validate_for_cell().map_err(|e| e.to_string());
            match bus::apply_change(&avoidance::ControllerParams::default(), b, &validate) {
                Ok((p, _, _)) => {
                    if p.d_b_m > 0.0 && p.d_b_m < p.d_m_m && p.d_m_m < p.d_i_m && p.v0_m_s > 0.0 && p.f0_n > 0.0 {
                        Outcome::Accepted
                    } else {
                        Outcome::Bug(format!("avoidance switched off: d_b {} d_m {} d_i {}", p.d_b_m, p.d_m_m, p.d_i_m))
                    }
                }
                Err(e) => Outcome::Refused(e),
            }
        }),
    });
    d
}

/// Inputs that crashed a decoder or broke its bound (found reading the decoders for this
/// test, issue 25), fixed since: run first, every time.
fn regressions() -> Vec<(&'static str, Vec<u8>)> {
    let huge_raw = |enc| encode(&CameraImage::new(1, "c", enc, [u32::MAX, u32::MAX], vec![0; 4]));
    let mut huge_fox = foxglove::encode_image(&CameraImage::new(1, "c", ImageEncoding::Rgb8, [1, 1], vec![1, 2, 3])).1;
    // The RawImage's width and height fields (3 and 4, varints) set to 2³² − 1 at the end.
    huge_fox.extend([0x18, 0xFF, 0xFF, 0xFF, 0xFF, 0x0F, 0x20, 0xFF, 0xFF, 0xFF, 0xFF, 0x0F]);
    // A 1 × 1 PNG whose header says 8000 × 8000 px (CRC made good).
    let mut png = vision::frame::encode_png(&image::RgbImage::from_pixel(1, 1, image::Rgb([9, 9, 9]))).unwrap();
    png[16..20].copy_from_slice(&8000u32.to_be_bytes());
    png[20..24].copy_from_slice(&8000u32.to_be_bytes());
    let crc = crc32fast::hash(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    let small_bvh_many_frames = SMALL_BVH.replace("Frames: 2", "Frames: 1000000").into_bytes();
    // MCAP records (opcode, u64 length, body) after the magic.
    let record = |op: u8, body: &[u8]| [&[op][..], &(body.len() as u64).to_le_bytes(), body].concat();
    let mcap_of = |records: &[Vec<u8>]| [&b"\x89MCAP0\r\n"[..], &records.concat()].concat();
    // A Channel (id 1, no schema) whose topic claims 2³² − 1 bytes.
    let long_topic = mcap_of(&[record(0x04, &[&[1, 0, 0, 0][..], &u32::MAX.to_le_bytes()].concat())]);
    // An uncompressed chunk holding a record that claims 2⁵⁸ bytes.
    let inner = [&[0x05u8][..], &(1u64 << 58).to_le_bytes()].concat();
    let chunk = [
        &[0u8; 16][..],
        &(inner.len() as u64).to_le_bytes(),
        &[0; 4],
        &[0; 4],
        &(inner.len() as u64).to_le_bytes(),
        &inner,
    ]
    .concat();
    let huge_inner = mcap_of(&[record(0x06, &chunk)]);
    vec![
        // CameraImage::check multiplied width × height × 3 unchecked: a panic in debug builds.
        ("veer.CameraImage", huge_raw(ImageEncoding::Rgb8)),
        ("veer.CameraImage", huge_raw(ImageEncoding::Mono16)),
        ("protocol::foxglove::decode_image", [&[1u8][..], &huge_fox].concat()),
        // A PNG header of 8000 × 8000 px in 70 bytes: the decoder's buffer would be 192 MB.
        ("vision::frame::decode_color", png.clone()),
        ("vision::frame::decode_depth", png),
        // `Frames: 1000000` in a tiny file reserved 8 B × 10⁶ × 9 channels.
        ("human::bvh::Bvh::parse", small_bvh_many_frames),
        // The mcap crate's reader reserved what these lengths say and aborted the process;
        // the project's reader (recording::records) checks every length against its bytes.
        ("recording::read_bytes", long_topic.clone()),
        ("recording::scan_bytes (camera frames)", long_topic),
        ("recording::read_bytes", huge_inner.clone()),
        ("recording::scan_bytes (camera frames)", huge_inner),
    ]
}

// ---------------------------------------------------------------------------------------
// The run.

struct Args {
    cases: u64,
    budget_s: f64,
    only: Vec<String>,
    seed: u64,
    case: Option<u64>,
}

fn args() -> Args {
    let mut a = Args { cases: 1_000_000, budget_s: 40.0, only: vec![], seed: 25, case: None };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = |what: &str| it.next().unwrap_or_else(|| panic!("{what} needs a value"));
        match arg.as_str() {
            "--cases" => a.cases = value("--cases").parse().expect("--cases N: a count"),
            "--budget-s" => a.budget_s = value("--budget-s").parse().expect("--budget-s S: seconds (0: none)"),
            "--only" => a.only.push(value("--only")),
            "--seed" => a.seed = value("--seed").parse().expect("--seed N"),
            "--case" => a.case = Some(value("--case").parse().expect("--case I")),
            // What libtest's harness would take (cargo test passes filters and these).
            "--nocapture" | "--quiet" | "-q" | "--include-ignored" | "--ignored" | "--exact" | "--show-output" => {}
            "--test-threads" | "--format" | "--color" => {
                let _ = value(&arg);
            }
            other if other.starts_with("--") => eprintln!("fuzz: {other} is not one of this test's flags; ignored"),
            filter => a.only.push(filter.to_string()),
        }
    }
    a
}

/// One case: whether the decoder accepted it, or what went wrong (a panic, the allocation
/// bound, an empty error, a promise broken).
fn check(d: &Decoder, input: &[u8]) -> Result<bool, String> {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (d.run)(input)));
    let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
    let bound = d.k.saturating_mul(input.len()).saturating_add(d.c);
    let result = match outcome {
        Err(p) => {
            let msg = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
            Err(format!("panicked: {}", msg.unwrap_or_default()))
        }
        Ok(Outcome::Bug(what)) => Err(what),
        Ok(Outcome::Refused(e)) if e.trim().is_empty() => Err("refused with an empty message".into()),
        Ok(Outcome::Refused(_)) => Ok(false),
        Ok(Outcome::Accepted) => Ok(true),
    };
    let accepted = result?;
    if peak > bound {
        return Err(format!(
            "allocated {peak} bytes at the peak for {} bytes of input (bound {} × len + {} = {bound})",
            input.len(),
            d.k,
            d.c
        ));
    }
    Ok(accepted)
}

fn refusal(d: &Decoder, input: &[u8]) -> String {
    match (d.run)(input) {
        Outcome::Refused(e) | Outcome::Bug(e) => e,
        Outcome::Accepted => "accepted".into(),
    }
}

fn save(name: &str, case: &str, input: &[u8]) -> std::path::PathBuf {
    let dir = common_repo().join("target/fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let file: String = name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    let path = dir.join(format!("{file}-{case}.bin"));
    let _ = std::fs::write(&path, input);
    path
}

fn main() {
    let a = args();
    let dir = std::env::temp_dir().join(format!("veer-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let all = decoders(&dir);
    let named = |d: &Decoder| a.only.iter().any(|o| d.name.contains(o.as_str()));
    for d in all.iter().filter(|d| d.open.is_some() && !named(d)) {
        println!("{:<44} OPEN, left out (run it with --only): {}", d.name, d.open.unwrap_or_default());
    }
    let picked: Vec<(usize, &Decoder)> =
        all.iter().enumerate().filter(|(_, d)| if a.only.is_empty() { d.open.is_none() } else { named(d) }).collect();
    assert!(
        !picked.is_empty(),
        "no decoder matches {:?}; the decoders: {:?}",
        a.only,
        all.iter().map(|d| d.name).collect::<Vec<_>>()
    );
    // Panics are counted, not printed a million times.
    std::panic::set_hook(Box::new(|_| {}));
    let started = Instant::now();
    let share = if a.budget_s > 0.0 { Some(Duration::from_secs_f64(a.budget_s / picked.len() as f64)) } else { None };
    let (mut passed, mut failed) = (0usize, 0usize);
    let mut total_cases = 0u64;
    for (di, d) in &picked {
        let mut failures: Vec<String> = Vec::new();
        // The fixed crashes first.
        for (k, (_, input)) in regressions().iter().filter(|(n, _)| *n == d.name).enumerate() {
            if let Err(e) = check(d, input) {
                let path = save(d.name, &format!("regression-{k}"), input);
                failures.push(format!("regression {k}: {e} (input: {})", path.display()));
            }
        }
        for (k, s) in d.seeds.iter().enumerate() {
            match check(d, s) {
                Ok(true) => {}
                // A seed the decoder refuses would make every case a mutation of garbage.
                Ok(false) => failures.push(format!("seed {k} is refused: {}", refusal(d, s))),
                Err(e) => failures.push(format!("seed {k} fails: {e}")),
            }
        }
        let t0 = Instant::now();
        let (mut cases, mut accepted, mut peak_ratio) = (0u64, 0u64, 0f64);
        let range: Box<dyn Iterator<Item = u64>> = match a.case {
            Some(c) => Box::new(c..=c),
            None => Box::new(0..a.cases),
        };
        for i in range {
            if share.is_some_and(|s| t0.elapsed() >= s) {
                break;
            }
            let mut rng = Rng::new(a.seed ^ ((*di as u64) << 40) ^ i.wrapping_mul(0xA24B_AED4_963E_E407));
            let input = mutate(&mut rng, &d.seeds, d.text);
            RUNNING.store((*di << 32) | (i as usize & 0xFFFF_FFFF), Ordering::Relaxed);
            let base = LIVE.load(Ordering::Relaxed);
            match check(d, &input) {
                Ok(ok) => {
                    let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
                    peak_ratio = peak_ratio.max(peak as f64 / (input.len().max(1)) as f64);
                    accepted += u64::from(ok);
                }
                Err(e) => {
                    if failures.len() < 5 {
                        let path = save(d.name, &format!("seed{}-case{i}", a.seed), &input);
                        failures.push(format!("case {i}: {e} (input: {})", path.display()));
                    }
                }
            }
            cases += 1;
        }
        total_cases += cases;
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "{:<44} {cases:>9} cases in {secs:>6.1} s, {:>5.1} % accepted, peak {peak_ratio:.0} B per input byte (bound {} × len + {} KiB): {}",
            d.name,
            100.0 * accepted as f64 / cases.max(1) as f64,
            d.k,
            d.c >> 10,
            if failures.is_empty() { "ok".to_string() } else { format!("{} FAILURES", failures.len()) }
        );
        for f in &failures {
            println!("    {f}");
        }
        if failures.is_empty() {
            passed += 1;
        } else {
            failed += 1;
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "fuzz: {total_cases} cases over {} decoders in {:.1} s (seed {})",
        picked.len(),
        started.elapsed().as_secs_f64(),
        a.seed
    );
    println!("{passed} passed, {failed} failed");
    if failed > 0 {
        std::process::exit(1);
    }
}
