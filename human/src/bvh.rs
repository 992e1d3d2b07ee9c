//! A BVH (Biovision hierarchy) motion capture: the parser and forward kinematics.
//!
//! The format: `HIERARCHY`, a `ROOT` joint and nested `JOINT`s, each with an `OFFSET` from
//! its parent and a `CHANNELS` list (any of `Xposition Yposition Zposition Xrotation
//! Yrotation Zrotation`, in any order), leaves closed by an `End Site` with its own
//! `OFFSET`; then `MOTION`, `Frames: N`, `Frame Time: dt` and N lines of channel values, in
//! the order the channels were declared. Rotations are in degrees.
//!
//! Forward kinematics ([`Bvh::positions`]): a joint's transform is its parent's, then a
//! translation by `OFFSET` plus its position channels, then its rotation channels applied
//! as intrinsic rotations in their listed order (`Zrotation Yrotation Xrotation` is
//! `Rz · Ry · Rx`), the convention of the Biovision format and of the CMU captures.
//! Positions come out in the file's units and axes; [`crate::player`] scales and turns them
//! into the cell frame.

use std::collections::HashSet;

use nalgebra::{Matrix3, Rotation3, Vector3};

/// Most joints (End Sites included) a file may declare.
pub const MAX_JOINTS: usize = 1024;
/// Most frames a file may hold.
pub const MAX_FRAMES: usize = 1_000_000;

/// One channel of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along x.
    Xposition,
    /// Translation along y.
    Yposition,
    /// Translation along z.
    Zposition,
    /// Rotation about x (degrees).
    Xrotation,
    /// Rotation about y (degrees).
    Yrotation,
    /// Rotation about z (degrees).
    Zrotation,
}

impl Channel {
    fn parse(word: &str) -> Option<Channel> {
        // Case-insensitive: some exporters write `Xrotation`, others `XRotation`.
        Some(match word.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
}

/// A joint of the hierarchy (an End Site is a joint without channels, named
/// `<parent>/end`).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name as in the file.
    pub name: String,
    /// Parent joint (index), `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent (file units).
    pub offset: Vector3<f64>,
    /// Channels, in file order.
    pub channels: Vec<Channel>,
    /// Index of its first channel in a frame's values.
    pub first_channel: usize,
    /// Whether this is an End Site.
    pub end_site: bool,
}

/// A parsed motion capture.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints, parents before children.
    pub joints: Vec<Joint>,
    /// Time between frames (s).
    pub frame_time_s: f64,
    /// Values of all channels, frame after frame.
    values: Vec<f64>,
    /// Channels per frame.
    channels: usize,
}

/// Why a BVH file could not be read. Lines count from 1.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhError {
    /// A word other than the grammar allows.
    #[error("line {line}: expected {expected}, found {found:?}")]
    Syntax {
        /// Line.
        line: usize,
        /// What the grammar wanted.
        expected: String,
        /// What was there.
        found: String,
    },
    /// The file ended early.
    #[error("unexpected end of file: expected {expected}")]
    Eof {
        /// What the grammar wanted.
        expected: String,
    },
    /// A `CHANNELS` count that does not match its list, or is more than 6.
    #[error("line {line}: joint {joint:?} declares {declared} channels but {problem}")]
    ChannelCount {
        /// Line.
        line: usize,
        /// Joint.
        joint: String,
        /// The count written.
        declared: String,
        /// What is wrong.
        problem: String,
    },
    /// Two joints of one name.
    #[error("line {line}: joint name {name:?} used twice")]
    DuplicateJoint {
        /// Line.
        line: usize,
        /// Name.
        name: String,
    },
    /// Too many joints or frames.
    #[error("{what}: {got}, at most {max}")]
    TooLarge {
        /// What.
        what: &'static str,
        /// How many.
        got: usize,
        /// Limit.
        max: usize,
    },
    /// A frame line with the wrong number of values.
    #[error("line {line}: frame {frame} has {got} values, the hierarchy has {expected} channels")]
    FrameValues {
        /// Line.
        line: usize,
        /// Frame (from 0).
        frame: usize,
        /// Values found.
        got: usize,
        /// Channels declared.
        expected: usize,
    },
    /// Fewer frame lines than `Frames:` says.
    #[error("`Frames: {declared}` but the file has {found} frame lines")]
    FrameCount {
        /// Declared.
        declared: usize,
        /// Found.
        found: usize,
    },
    /// A value that is not a finite number.
    #[error("line {line}: {what} {value:?} is not a finite number")]
    Number {
        /// Line.
        line: usize,
        /// Which value.
        what: String,
        /// The text.
        value: String,
    },
}

/// Words with their line numbers.
struct Words<'a> {
    words: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Words<'a> {
    fn new(text: &'a str) -> Self {
        let words = text.lines().enumerate().flat_map(|(i, l)| l.split_whitespace().map(move |w| (i + 1, w))).collect();
        Self { words, at: 0 }
    }

    fn next(&mut self, expected: &str) -> Result<(usize, &'a str), BvhError> {
        let w = self.words.get(self.at).copied().ok_or_else(|| BvhError::Eof { expected: expected.into() })?;
        self.at += 1;
        Ok(w)
    }

    fn peek(&self) -> Option<(usize, &'a str)> {
        self.words.get(self.at).copied()
    }

    fn expect(&mut self, word: &str) -> Result<usize, BvhError> {
        let (line, w) = self.next(&format!("{word:?}"))?;
        if w.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(BvhError::Syntax { line, expected: format!("{word:?}"), found: w.into() })
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, BvhError> {
        let (line, w) = self.next(what)?;
        number(line, what, w)
    }
}

fn number(line: usize, what: &str, w: &str) -> Result<f64, BvhError> {
    match w.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(BvhError::Number { line, what: what.into(), value: w.into() }),
    }
}

impl Bvh {
    /// Parse the text of a BVH file.
    pub fn parse(text: &str) -> Result<Bvh, BvhError> {
        // The hierarchy is read word by word; the motion part line by line (one frame a line).
        let motion_at = find_motion(text);
        let (head, motion) = text.split_at(motion_at.unwrap_or(text.len()));
        let mut w = Words::new(head);
        w.expect("HIERARCHY")?;
        w.expect("ROOT")?;
        let mut joints = Vec::new();
        let mut names = HashSet::new();
        let mut channels = 0;
        parse_joint(&mut w, None, &mut joints, &mut names, &mut channels)?;
        if let Some((line, word)) = w.peek() {
            return Err(BvhError::Syntax { line, expected: "MOTION after the root joint".into(), found: word.into() });
        }
        if motion_at.is_none() {
            return Err(BvhError::Eof { expected: "MOTION".into() });
        }
        let first_motion_line = head.lines().count() + 1;
        let (frame_time_s, values) = parse_motion(motion, first_motion_line, channels)?;
        Ok(Bvh { joints, frame_time_s, values, channels })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.len().checked_div(self.channels).unwrap_or(0)
    }

    /// Duration (s): frames × frame time.
    pub fn duration_s(&self) -> f64 {
        self.frames() as f64 * self.frame_time_s
    }

    /// The joint named `name`.
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The channel values of frame `k` (clamped to the last frame; empty without frames).
    pub fn frame(&self, k: usize) -> &[f64] {
        let n = self.frames();
        if n == 0 {
            return &[];
        }
        let k = k.min(n - 1);
        &self.values[k * self.channels..(k + 1) * self.channels]
    }

    /// Positions of every joint at frame `k` (file units and axes), in joint order.
    pub fn positions(&self, k: usize, out: &mut Vec<Vector3<f64>>) {
        let values = self.frame(k);
        out.clear();
        let mut rot: Vec<Matrix3<f64>> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let mut t = j.offset;
            let mut r = Matrix3::identity();
            for (c, ch) in j.channels.iter().enumerate() {
                let v = values.get(j.first_channel + c).copied().unwrap_or(0.0);
                let axis = match ch {
                    Channel::Xposition => {
                        t.x += v;
                        continue;
                    }
                    Channel::Yposition => {
                        t.y += v;
                        continue;
                    }
                    Channel::Zposition => {
                        t.z += v;
                        continue;
                    }
                    Channel::Xrotation => Vector3::x_axis(),
                    Channel::Yrotation => Vector3::y_axis(),
                    Channel::Zrotation => Vector3::z_axis(),
                };
                r *= Rotation3::from_axis_angle(&axis, v.to_radians()).matrix();
            }
            let (p, r) = match j.parent {
                Some(p) => (out[p] + rot[p] * t, rot[p] * r),
                None => (t, r),
            };
            out.push(p);
            rot.push(r);
        }
    }
}

/// Byte offset of the `MOTION` keyword (at the start of a line's words).
fn find_motion(text: &str) -> Option<usize> {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.trim().eq_ignore_ascii_case("MOTION") {
            return Some(at);
        }
        at += line.len();
    }
    None
}

fn parse_joint(
    w: &mut Words<'_>,
    parent: Option<usize>,
    joints: &mut Vec<Joint>,
    names: &mut HashSet<String>,
    channels: &mut usize,
) -> Result<(), BvhError> {
    let (line, name) = w.next("a joint name")?;
    if name == "{" {
        return Err(BvhError::Syntax { line, expected: "a joint name".into(), found: name.into() });
    }
    if !names.insert(name.to_string()) {
        return Err(BvhError::DuplicateJoint { line, name: name.into() });
    }
    w.expect("{")?;
    w.expect("OFFSET")?;
    let offset = Vector3::new(w.number("OFFSET x")?, w.number("OFFSET y")?, w.number("OFFSET z")?);
    let cline = w.expect("CHANNELS")?;
    let (_, count_word) = w.next("a channel count")?;
    let bad = |problem: String| BvhError::ChannelCount {
        line: cline,
        joint: name.into(),
        declared: count_word.into(),
        problem,
    };
    let count: usize = count_word.parse().map_err(|_| bad("that is not a count".into()))?;
    if count > 6 {
        return Err(bad("a joint has at most 6".into()));
    }
    let mut list = Vec::with_capacity(count);
    for _ in 0..count {
        let (line, word) = w.next("a channel name")?;
        match Channel::parse(word) {
            Some(c) => list.push(c),
            None => return Err(bad(format!("line {line} has {word:?} where channel {} should be", list.len() + 1))),
        }
    }
    if let Some((_, word)) = w.peek()
        && Channel::parse(word).is_some()
    {
        return Err(bad(format!("more channel names follow ({word:?})")));
    }
    let me = joints.len();
    joints.push(Joint { name: name.into(), parent, offset, channels: list, first_channel: *channels, end_site: false });
    *channels += count;
    if joints.len() > MAX_JOINTS {
        return Err(BvhError::TooLarge { what: "joints", got: joints.len(), max: MAX_JOINTS });
    }
    loop {
        let (line, word) = w.next("JOINT, End Site or }")?;
        match word.to_ascii_uppercase().as_str() {
            "JOINT" => parse_joint(w, Some(me), joints, names, channels)?,
            "END" => {
                w.expect("Site")?;
                w.expect("{")?;
                w.expect("OFFSET")?;
                let offset = Vector3::new(w.number("OFFSET x")?, w.number("OFFSET y")?, w.number("OFFSET z")?);
                w.expect("}")?;
                joints.push(Joint {
                    name: format!("{name}/end"),
                    parent: Some(me),
                    offset,
                    channels: vec![],
                    first_channel: *channels,
                    end_site: true,
                });
            }
            "}" => return Ok(()),
            _ => return Err(BvhError::Syntax { line, expected: "JOINT, End Site or }".into(), found: word.into() }),
        }
    }
}

fn parse_motion(motion: &str, first_line: usize, channels: usize) -> Result<(f64, Vec<f64>), BvhError> {
    let mut lines = motion.lines().enumerate().map(|(i, l)| (first_line + i, l)).filter(|(_, l)| !l.trim().is_empty());
    let _motion = lines.next();
    let (line, frames_line) = lines.next().ok_or(BvhError::Eof { expected: "Frames: N".into() })?;
    let declared = frames_line
        .trim()
        .strip_prefix("Frames:")
        .and_then(|n| n.trim().parse::<usize>().ok())
        .ok_or_else(|| BvhError::Syntax { line, expected: "Frames: N".into(), found: frames_line.trim().into() })?;
    if declared > MAX_FRAMES {
        return Err(BvhError::TooLarge { what: "frames", got: declared, max: MAX_FRAMES });
    }
    let (line, time_line) = lines.next().ok_or(BvhError::Eof { expected: "Frame Time: dt".into() })?;
    let dt = time_line.trim().strip_prefix("Frame Time:").ok_or_else(|| BvhError::Syntax {
        line,
        expected: "Frame Time: dt".into(),
        found: time_line.trim().into(),
    })?;
    let frame_time_s = number(line, "Frame Time", dt.trim())?;
    if frame_time_s <= 0.0 {
        return Err(BvhError::Number { line, what: "Frame Time (positive)".into(), value: dt.trim().into() });
    }
    // The declared count is the file's word: reserve no more than the text can hold (a
    // value takes a digit and a separator), so a tiny file saying `Frames: 1000000` reserves
    // nothing like 8 bytes × 10⁶ × its channels (a regression case of tests/fuzz.rs).
    let mut values = Vec::with_capacity(declared.saturating_mul(channels).min(motion.len() / 2 + 1));
    let mut found = 0;
    for (line, text) in lines {
        let before = values.len();
        for (c, word) in text.split_whitespace().enumerate() {
            values.push(number(line, &format!("frame {found} channel {}", c + 1), word)?);
        }
        let got = values.len() - before;
        if got != channels {
            return Err(BvhError::FrameValues { line, frame: found, got, expected: channels });
        }
        found += 1;
        if found > declared {
            break;
        }
    }
    if found != declared {
        return Err(BvhError::FrameCount { declared, found });
    }
    Ok((frame_time_s, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = "HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT arm
  {
    OFFSET 1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -2 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 90
";

    #[test]
    fn hierarchy_channels_and_end_sites() {
        let b = Bvh::parse(TWO).unwrap();
        assert_eq!(b.joints.len(), 3);
        assert_eq!(b.joints[2].name, "arm/end");
        assert!(b.joints[2].end_site);
        assert_eq!(b.joints[1].first_channel, 6);
        assert_eq!(b.frames(), 2);
        assert_eq!(b.duration_s(), 1.0);
    }

    #[test]
    fn forward_kinematics_follows_the_channel_order() {
        let b = Bvh::parse(TWO).unwrap();
        let mut p = Vec::new();
        b.positions(0, &mut p);
        assert!((p[1] - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((p[2] - Vector3::new(1.0, -2.0, 0.0)).norm() < 1e-12);
        // Frame 1: root at (1, 2, 3) turned 90° about z; the arm turns another 90° about z.
        b.positions(1, &mut p);
        assert!((p[0] - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
        // Root z 90°: the arm offset (1, 0, 0) points along +y.
        assert!((p[1] - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-12, "{}", p[1]);
        // 180° in all: the end offset (0, -2, 0) points along +y.
        assert!((p[2] - Vector3::new(1.0, 5.0, 3.0)).norm() < 1e-12, "{}", p[2]);
    }

    #[test]
    fn intrinsic_order_matters() {
        // Z then X (intrinsic) differs from X then Z: both orders are honoured.
        let file = |order: &str, values: &str| {
            format!(
                "HIERARCHY\nROOT r\n{{\nOFFSET 0 0 0\nCHANNELS 2 {order}\nEnd Site\n{{\nOFFSET 0 1 0\n}}\n}}\nMOTION\nFrames: 1\nFrame Time: 0.1\n{values}\n"
            )
        };
        let mut p = Vec::new();
        Bvh::parse(&file("Zrotation Xrotation", "90 90")).unwrap().positions(0, &mut p);
        // Rz(90) Rx(90) (0,1,0) = Rz(90) (0,0,1) = (0,0,1).
        assert!((p[1] - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12, "{}", p[1]);
        Bvh::parse(&file("Xrotation Zrotation", "90 90")).unwrap().positions(0, &mut p);
        // Rx(90) Rz(90) (0,1,0) = Rx(90) (-1,0,0) = (-1,0,0).
        assert!((p[1] - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12, "{}", p[1]);
    }

    #[test]
    fn bad_files_say_where() {
        let e = |t: &str| Bvh::parse(t).unwrap_err().to_string();
        let count = TWO.replace("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation");
        let m = e(&count);
        assert!(m.contains("line 9") && m.contains("\"arm\"") && m.contains("declares 2 channels"), "{m}");
        let four = TWO.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 4 Xrotation Yrotation Zrotation");
        assert!(e(&four).contains("declares 4 channels"), "{}", e(&four));
        let short = TWO.replace("1 2 3 90 0 0 0 0 90", "1 2 3 90 0 0 0 0");
        assert!(e(&short).contains("frame 1 has 8 values") && e(&short).contains("9 channels"), "{}", e(&short));
        let nan = TWO.replace("1 2 3 90", "1 NaN 3 90");
        assert!(e(&nan).contains("\"NaN\" is not a finite number"), "{}", e(&nan));
        let frames = TWO.replace("Frames: 2", "Frames: 3");
        assert!(e(&frames).contains("`Frames: 3` but the file has 2"), "{}", e(&frames));
        let dup = TWO.replace("JOINT arm", "JOINT hips");
        assert!(e(&dup).contains("\"hips\" used twice"), "{}", e(&dup));
        let cut = &TWO[..TWO.find("End Site").unwrap()];
        assert!(e(cut).contains("end of file"), "{}", e(cut));
        assert!(e("").contains("HIERARCHY"));
        let bogus = TWO.replace("Yrotation Zrotation\n", "Yrotation Wrotation\n");
        assert!(e(&bogus).contains("\"Wrotation\""), "{}", e(&bogus));
        let time = TWO.replace("Frame Time: 0.5", "Frame Time: -1");
        assert!(e(&time).contains("Frame Time"), "{}", e(&time));
    }
}
