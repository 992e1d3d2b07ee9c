//! Tracks over frames: stable ids and velocities for the blobs on the table.
//!
//! Each frame's measurements (class, table position, table area) are associated with the
//! tracks of the same class greedily by distance to the track's prediction, nearest pair
//! first, within `gate_m`. Each track runs an α–β filter (a steady-state Kalman filter of a
//! constant-velocity target): predicted `x⁻ = x + v·Δt`, residual `r = z − x⁻`, then
//! `x = x⁻ + α·r`, `v = v + (β/Δt)·r`. The default β = α²/(2 − α) is Kalata's critically
//! damped choice. A measurement whose area is below `occluded_area_ratio` of the largest
//! the track has had (an arm passing over the object, the image border) is partly hidden: its centroid is
//! biased, so the track coasts on its prediction and keeps its velocity. A new track is
//! reported after `min_hits` frames; a track unseen for more than `max_missed` frames is
//! dropped. Ids start at `id_base` and are never reused.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// Tunables of the tracker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackParams {
    /// Largest distance between a prediction and its measurement (m). Default 0.05.
    pub gate_m: f64,
    /// Position gain α ∈ (0, 1]. Default 0.5.
    pub alpha: f64,
    /// Velocity gain β; default α²/(2 − α) = 0.1667.
    pub beta: f64,
    /// Frames a track may go unseen before it is dropped. Default 5.
    pub max_missed: u32,
    /// Frames a track must be seen before it is reported. Default 2.
    pub min_hits: u32,
    /// A measurement with less than this fraction of the track's area is partly hidden.
    /// Default 0.9 (a disc a tenth hidden has its centroid off by a tenth of its radius).
    pub occluded_area_ratio: f64,
    /// The first id (then +1 per new track). Default 1000, clear of scripted obstacles.
    pub id_base: u32,
}

impl Default for TrackParams {
    fn default() -> Self {
        let alpha = 0.5;
        Self {
            gate_m: 0.05,
            alpha,
            beta: alpha * alpha / (2.0 - alpha),
            max_missed: 5,
            min_hits: 2,
            occluded_area_ratio: 0.9,
            id_base: 1000,
        }
    }
}

impl TrackParams {
    /// Check the ranges; the message names the offending value.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.gate_m.is_finite() && self.gate_m > 0.0) {
            return Err(format!("gate_m = {} must be positive", self.gate_m));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!("alpha = {} must lie in (0, 1]", self.alpha));
        }
        if !(self.beta >= 0.0 && self.beta < 2.0) {
            return Err(format!("beta = {} must lie in [0, 2)", self.beta));
        }
        if !(0.0..=1.0).contains(&self.occluded_area_ratio) {
            return Err(format!("occluded_area_ratio = {} must lie in [0, 1]", self.occluded_area_ratio));
        }
        Ok(())
    }
}

/// One observation: on the table (`D = 2`) or in space (`D = 3`, depth clusters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement<const D: usize = 2> {
    /// Class index.
    pub class: usize,
    /// Position (m).
    pub position_m: [f64; D],
    /// Size: area on the table (m²), or a cluster's voxel count.
    pub area_m2: f64,
    /// Known to be cut off (at the image border).
    pub clipped: bool,
}

/// A tracked object.
#[derive(Debug, Clone, PartialEq)]
pub struct Track<const D: usize = 2> {
    /// Stable id.
    pub id: u32,
    /// Class index.
    pub class: usize,
    /// Filtered position (m).
    pub position_m: SVector<f64, D>,
    /// Filtered velocity (m/s).
    pub velocity_m_s: SVector<f64, D>,
    /// Area when fully seen (m², the largest measured: what is on the table does not shrink).
    pub area_m2: f64,
    /// Frames seen.
    pub hits: u32,
    /// Consecutive frames unseen.
    pub missed: u32,
    /// Whether the last measurement was partly hidden.
    pub occluded: bool,
    /// Index of the measurement of the last frame (`None` when unseen).
    pub measurement: Option<usize>,
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker<const D: usize = 2> {
    params: TrackParams,
    tracks: Vec<Track<D>>,
    next_id: u32,
    last_ns: Option<u64>,
    pairs: Vec<(f64, usize, usize)>,
}

/// A frame older than the previous one.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("frame at {stamp_ns} ns is not after the previous frame at {last_ns} ns")]
pub struct OutOfOrder {
    /// The frame's stamp.
    pub stamp_ns: u64,
    /// The previous stamp.
    pub last_ns: u64,
}

impl<const D: usize> Tracker<D> {
    /// An empty tracker.
    pub fn new(params: TrackParams) -> Self {
        let next_id = params.id_base;
        Self { params, tracks: Vec::new(), next_id, last_ns: None, pairs: Vec::new() }
    }

    /// Every live track (also those not yet reported).
    pub fn all(&self) -> &[Track<D>] {
        &self.tracks
    }

    /// The tracks to report: seen `min_hits` times and not lost.
    pub fn reported(&self) -> impl Iterator<Item = &Track<D>> {
        self.tracks.iter().filter(|t| t.hits >= self.params.min_hits)
    }

    /// Update with the measurements of the frame at `stamp_ns`.
    pub fn update(&mut self, stamp_ns: u64, meas: &[Measurement<D>]) -> Result<(), OutOfOrder> {
        let dt = match self.last_ns {
            Some(last) if stamp_ns <= last => return Err(OutOfOrder { stamp_ns, last_ns: last }),
            Some(last) => (stamp_ns - last) as f64 * 1e-9,
            None => 0.0,
        };
        self.last_ns = Some(stamp_ns);
        let p = &self.params;
        // Predict.
        for t in &mut self.tracks {
            t.position_m += t.velocity_m_s * dt;
            t.measurement = None;
        }
        // Associate: nearest pairs first.
        self.pairs.clear();
        for (ti, t) in self.tracks.iter().enumerate() {
            for (mi, m) in meas.iter().enumerate() {
                let d = (SVector::<f64, D>::from(m.position_m) - t.position_m).norm();
                if m.class == t.class && d <= p.gate_m {
                    self.pairs.push((d, ti, mi));
                }
            }
        }
        self.pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut used = vec![false; meas.len()];
        for &(_, ti, mi) in &self.pairs {
            if used[mi] || self.tracks[ti].measurement.is_some() {
                continue;
            }
            used[mi] = true;
            let (t, m) = (&mut self.tracks[ti], &meas[mi]);
            t.measurement = Some(mi);
            t.hits += 1;
            t.missed = 0;
            t.occluded = m.clipped || m.area_m2 < p.occluded_area_ratio * t.area_m2;
            if t.occluded {
                continue;
            }
            let r = SVector::<f64, D>::from(m.position_m) - t.position_m;
            t.position_m += r * p.alpha;
            if dt > 0.0 {
                t.velocity_m_s += r * (p.beta / dt);
            }
            t.area_m2 = t.area_m2.max(m.area_m2);
        }
        // Age the unseen, drop the lost.
        for t in &mut self.tracks {
            if t.measurement.is_none() {
                t.missed += 1;
            }
        }
        let max_missed = p.max_missed;
        self.tracks.retain(|t| t.missed <= max_missed);
        // Start tracks for the rest.
        for (mi, m) in meas.iter().enumerate() {
            if used[mi] {
                continue;
            }
            self.tracks.push(Track {
                id: self.next_id,
                class: m.class,
                position_m: m.position_m.into(),
                velocity_m_s: SVector::zeros(),
                area_m2: m.area_m2,
                hits: 1,
                missed: 0,
                occluded: m.clipped,
                measurement: Some(mi),
            });
            self.next_id = self.next_id.wrapping_add(1);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn m(x: f64, y: f64) -> Measurement {
        Measurement { class: 0, position_m: [x, y], area_m2: 1e-3, clipped: false }
    }

    #[test]
    fn constant_velocity_is_learnt_and_ids_stay() {
        let mut tr: Tracker = Tracker::new(TrackParams::default());
        let v = [0.1, -0.05];
        for k in 0..60u64 {
            let t = k as f64 / 30.0;
            tr.update(k * 33_333_333 + 1, &[m(0.2 + v[0] * t, 0.1 + v[1] * t), m(-0.3, 0.4)]).expect("in order");
        }
        let ids: Vec<u32> = tr.reported().map(|t| t.id).collect();
        assert_eq!(ids, vec![1000, 1001]);
        let t = &tr.all()[0];
        assert!((t.velocity_m_s - Vector2::from(v)).norm() < 1e-3, "{:?}", t.velocity_m_s);
    }

    #[test]
    fn occluded_measurements_do_not_move_the_track() {
        let mut tr: Tracker = Tracker::new(TrackParams::default());
        tr.update(1, &[m(0.0, 0.0)]).expect("first");
        tr.update(2, &[m(0.0, 0.0)]).expect("second");
        let hidden = Measurement { area_m2: 0.4e-3, ..m(0.01, 0.0) };
        tr.update(3, &[hidden]).expect("third");
        assert!(tr.all()[0].occluded && tr.all()[0].position_m.norm() < 1e-12);
    }

    #[test]
    fn lost_tracks_go_and_ids_are_not_reused() {
        let mut tr: Tracker = Tracker::new(TrackParams { max_missed: 2, ..TrackParams::default() });
        tr.update(1, &[m(0.0, 0.0)]).expect("1");
        for k in 2..6 {
            tr.update(k, &[]).expect("k");
        }
        assert!(tr.all().is_empty());
        tr.update(7, &[m(0.0, 0.0)]).expect("7");
        assert_eq!(tr.all()[0].id, 1001);
        assert_eq!(tr.update(7, &[]), Err(OutOfOrder { stamp_ns: 7, last_ns: 7 }));
    }
}
