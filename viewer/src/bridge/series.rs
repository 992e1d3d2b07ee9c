//! The batched series of one arm: registered once, at the bridge's start (see
//! [`super::batch`]).

use super::batch::{ScalarRows, SeriesId};
use crate::layout::{self, ArmPaths};

/// The batched series of one arm.
pub(super) struct ArmSeries {
    pub(super) q_fraction: SeriesId,
    pub(super) qd_fraction: SeriesId,
    pub(super) tau: SeriesId,
    pub(super) q_target: SeriesId,
    pub(super) command: SeriesId,
    pub(super) q_limits: SeriesId,
    pub(super) qd_limits: SeriesId,
    pub(super) d_m: SeriesId,
    pub(super) d_b: SeriesId,
    pub(super) tracking_error: SeriesId,
    pub(super) compute_time: SeriesId,
    /// `activation/<gain>` by gain: alpha_v, alpha_h, lambda, alpha_f, alpha_t.
    pub(super) activation: [SeriesId; 5],
    /// `distance/link_<k>`, registered when link `k` first has a critical point.
    pub(super) link_distance: Vec<Option<SeriesId>>,
    /// Rates of the arm's four topics (state, status, command, target).
    pub(super) rates: [SeriesId; 4],
}

/// The gains plotted under `activation/`, in [`ArmSeries::activation`]'s order.
pub(super) const GAINS: [&str; 5] = ["alpha_v", "alpha_h", "lambda", "alpha_f", "alpha_t"];

impl ArmSeries {
    pub(super) fn new(batch: &mut ScalarRows, p: &ArmPaths, n: usize) -> Self {
        Self {
            q_fraction: batch.series(&p.q_fraction, n),
            qd_fraction: batch.series(&p.qd_fraction, n),
            tau: batch.series(&p.tau, n),
            q_target: batch.series(&p.q_target, n),
            command: batch.series(&p.command, n),
            q_limits: batch.series(&p.q_limits, 2),
            qd_limits: batch.series(&p.qd_limits, 2),
            d_m: batch.series(&p.d_m, 1),
            d_b: batch.series(&p.d_b, 1),
            tracking_error: batch.series(&p.tracking_error, 1),
            compute_time: batch.series(&p.compute_time, 1),
            activation: GAINS.map(|g| batch.series(&format!("{}/{g}", p.activation), 1)),
            link_distance: Vec::new(),
            rates: [0, 1, 2, 3].map(|k| batch.series(&layout::rate(&p.topics[k]), 1)),
        }
    }

    pub(super) fn link(&mut self, batch: &mut ScalarRows, p: &ArmPaths, link: usize) -> SeriesId {
        if self.link_distance.len() <= link {
            self.link_distance.resize(link + 1, None);
        }
        *self.link_distance[link].get_or_insert_with(|| batch.series(&format!("{}/link_{link}", p.distance), 1))
    }
}
