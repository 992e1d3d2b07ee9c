//! A controller's status in the viewer: per-link distances, the `d_m` / `d_b` and limit
//! lines, tracking error, the method's activation, compute time; events for an abort,
//! stale perception, a parameter change and dropped messages.

use std::sync::Arc;

use protocol::{ControllerStatus, Method};

use super::{Bridge, copy, repeated};
use crate::ViewerError;

impl Bridge {
    /// The status of arm `arm`'s controller.
    pub fn status(&mut self, arm: usize, msg: &ControllerStatus) -> Result<(), ViewerError> {
        let scene_period = self.scene_period_ns;
        let a = self.arm(arm)?;
        if repeated(&mut a.last_seq[1], msg.seq) {
            return Ok(());
        }
        self.batch_due(msg.stamp_ns)?;
        let a = &mut self.arms[arm];
        let th = a.thresholds;
        // Events are rare: their texts are made only when something changed.
        let changed = (msg.aborted && !a.aborted)
            || msg.stale_perception != a.stale
            || msg.params_rev != a.params_rev
            || msg.dropped.iter().any(|d| a.drops.get(&d.topic).is_none_or(|&c| d.count > c));
        if changed {
            self.status_events(arm, msg)?;
        }
        let a = &mut self.arms[arm];
        a.aborted = msg.aborted;
        a.stale = msg.stale_perception;
        a.params_rev = msg.params_rev;
        let lines_due = a.lines_ns.is_none_or(|s| msg.stamp_ns < s || msg.stamp_ns - s >= scene_period);
        if lines_due {
            a.lines_ns = Some(msg.stamp_ns);
        }
        copy::keep(&mut a.status, msg);
        // Per link: the smallest distance of its critical points.
        a.link_min_m.iter_mut().for_each(|d| *d = f64::INFINITY);
        let (mut act, mut alpha_h) = (0.0f64, 0.0f64);
        for c in &msg.critical {
            let k = c.link as usize;
            if a.link_min_m.len() <= k {
                a.link_min_m.resize(k + 1, f64::INFINITY);
            }
            a.link_min_m[k] = a.link_min_m[k].min(c.distance_m);
            act = act.max(c.activation);
            alpha_h = alpha_h.max(c.alpha_h);
        }
        let t = msg.stamp_ns;
        for k in 0..a.link_min_m.len() {
            let d = a.link_min_m[k];
            if d.is_finite() {
                let id = a.series.link(&mut self.batch, &a.paths, k);
                self.batch.push1(id, t, d)?;
            }
        }
        let s = &a.series;
        if lines_due {
            self.batch.push1(s.d_m, t, th.d_m_m)?;
            self.batch.push1(s.d_b, t, th.d_b_m)?;
            self.batch.push(s.q_limits, t, [-1.0, 1.0].into_iter())?;
            self.batch.push(s.qd_limits, t, [-1.0, 1.0].into_iter())?;
        }
        self.batch.push1(s.tracking_error, t, msg.tracking_error)?;
        // The method's gain, in GAINS' order.
        let gain = match msg.method {
            Method::Ex | Method::Ap => Some(0),
            Method::Pt => Some(2),
            Method::Vf => Some(3),
            Method::Tf => Some(4),
            // CF has no gain; the QP's activation (its damper's tightness) is none of them.
            Method::Cf | Method::Qp => None,
        };
        if let Some(g) = gain {
            self.batch.push1(s.activation[g], t, act)?;
        }
        if msg.method == Method::Ex {
            self.batch.push1(s.activation[1], t, alpha_h)?;
        }
        self.batch.push1(s.compute_time, t, msg.compute_time_ns as f64 / 1e3)?;
        self.arm_rate(arm, 1, msg.stamp_ns)
    }

    /// The events of a status that changed something (abort, stale perception, parameters,
    /// dropped messages), against the arm's flags before it.
    fn status_events(&mut self, arm: usize, msg: &ControllerStatus) -> Result<(), ViewerError> {
        let a = &mut self.arms[arm];
        let paths = Arc::clone(&a.paths);
        let mut events: Vec<(&str, String)> = Vec::new();
        if msg.aborted && !a.aborted {
            events.push((
                rerun::TextLogLevel::ERROR,
                format!("{}: task aborted ({}), only avoidance acts", paths.plots, msg.method),
            ));
        }
        if msg.stale_perception != a.stale {
            events.push(if msg.stale_perception {
                (
                    rerun::TextLogLevel::WARN,
                    format!("{}: perception is stale: task stopped, avoidance goes on", paths.plots),
                )
            } else {
                (rerun::TextLogLevel::INFO, format!("{}: perception fresh again: task resumed", paths.plots))
            });
        }
        if msg.params_rev != a.params_rev {
            events.push((
                rerun::TextLogLevel::INFO,
                format!("{}: parameters changed (revision {}, method {})", paths.plots, msg.params_rev, msg.method),
            ));
        }
        let mut grown = Vec::new();
        for d in &msg.dropped {
            let before = a.drops.insert(d.topic.clone(), d.count).unwrap_or(0);
            if d.count > before {
                grown.push(d);
            }
        }
        for d in grown {
            self.drops(msg.stamp_ns, &d.topic, d.count, &d.last_reason)?;
        }
        for (level, text) in events {
            self.event(msg.stamp_ns, level, &text)?;
        }
        Ok(())
    }
}
