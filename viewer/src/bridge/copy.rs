//! Keeping the newest message of a kind without allocating: a derived `Clone` makes new
//! vectors every time, these copy into the ones already held (`Vec::clone_from` keeps the
//! capacity). The structs are taken apart field by field, so a field added to a message
//! fails to compile here instead of being dropped silently. The first copy reserves room for
//! the longest message `protocol` accepts (`MAX_JOINTS`, `MAX_ITEMS`), so a message longer
//! than those before it allocates nothing either.

use protocol::{ArmState, Contacts, ControllerStatus, MAX_ITEMS, MAX_JOINTS, ObstacleSet, Skeleton};

/// `dst` becomes a copy of `src`, reusing `dst`'s buffers.
pub(super) fn keep<T: Reuse + Clone>(dst: &mut Option<T>, src: &T) {
    match dst {
        Some(d) => d.copy_from(src),
        None => {
            let mut d = src.clone();
            d.reserve_max();
            *dst = Some(d);
        }
    }
}

/// Room for `max` items in `v`.
fn room<T>(v: &mut Vec<T>, max: usize) {
    v.reserve(max.saturating_sub(v.len()));
}

/// A message that can be copied into an existing one.
pub(super) trait Reuse {
    /// `self` becomes a copy of `src`.
    fn copy_from(&mut self, src: &Self);
    /// Make room for the longest valid message.
    fn reserve_max(&mut self);
}

impl Reuse for ArmState {
    fn reserve_max(&mut self) {
        room(&mut self.q_rad, MAX_JOINTS);
        room(&mut self.qd_rad_s, MAX_JOINTS);
        room(&mut self.tau_nm, MAX_JOINTS);
        room(&mut self.bumpers, MAX_JOINTS);
        room(&mut self.contact_points_m, MAX_JOINTS);
    }

    fn copy_from(&mut self, src: &Self) {
        let ArmState { version, seq, stamp_ns, q_rad, qd_rad_s, tau_nm, bumpers, contact_points_m, held } = src;
        self.version = *version;
        self.seq = *seq;
        self.stamp_ns = *stamp_ns;
        self.q_rad.clone_from(q_rad);
        self.qd_rad_s.clone_from(qd_rad_s);
        self.tau_nm.clone_from(tau_nm);
        self.bumpers.clone_from(bumpers);
        self.contact_points_m.clone_from(contact_points_m);
        self.held = *held;
    }
}

impl Reuse for ControllerStatus {
    fn reserve_max(&mut self) {
        room(&mut self.critical, MAX_ITEMS);
        room(&mut self.dropped, 16);
    }

    fn copy_from(&mut self, src: &Self) {
        let ControllerStatus {
            version,
            seq,
            stamp_ns,
            method,
            params_rev,
            critical,
            min_distance_m,
            tracking_error,
            aborted,
            stale_perception,
            compute_time_ns,
            dropped,
            obstacles,
            obstacles_stamp_ns,
            solver_failures,
        } = src;
        self.version = *version;
        self.seq = *seq;
        self.stamp_ns = *stamp_ns;
        self.method = *method;
        self.params_rev = *params_rev;
        self.critical.clone_from(critical);
        self.min_distance_m = *min_distance_m;
        self.tracking_error = *tracking_error;
        self.aborted = *aborted;
        self.stale_perception = *stale_perception;
        self.compute_time_ns = *compute_time_ns;
        // `DropCount` holds strings: copied element by element (`String::clone_from`).
        self.dropped.truncate(dropped.len());
        let n = self.dropped.len();
        for (d, s) in self.dropped.iter_mut().zip(dropped) {
            d.topic.clone_from(&s.topic);
            d.count = s.count;
            d.last_reason.clone_from(&s.last_reason);
        }
        self.dropped.extend(dropped[n..].iter().cloned());
        self.obstacles = *obstacles;
        self.obstacles_stamp_ns = *obstacles_stamp_ns;
        self.solver_failures = *solver_failures;
    }
}

impl Reuse for Contacts {
    fn reserve_max(&mut self) {
        room(&mut self.contacts, MAX_ITEMS);
    }

    fn copy_from(&mut self, src: &Self) {
        let Contacts { version, stamp_ns, contacts, sensor_force_n } = src;
        self.version = *version;
        self.stamp_ns = *stamp_ns;
        self.contacts.clone_from(contacts);
        self.sensor_force_n = *sensor_force_n;
    }
}

impl Reuse for ObstacleSet {
    fn reserve_max(&mut self) {
        room(&mut self.obstacles, MAX_ITEMS);
    }

    fn copy_from(&mut self, src: &Self) {
        let ObstacleSet { version, stamp_ns, sent_ns, source, obstacles } = src;
        self.version = *version;
        self.stamp_ns = *stamp_ns;
        self.sent_ns = *sent_ns;
        self.source.clone_from(source);
        // Spheres, capsules and boxes copy in place; a hull's points are new vectors.
        self.obstacles.clone_from(obstacles);
    }
}

impl Reuse for Skeleton {
    fn reserve_max(&mut self) {
        room(&mut self.joints, MAX_ITEMS);
    }

    fn copy_from(&mut self, src: &Self) {
        let Skeleton { version, stamp_ns, source, person_id, joints } = src;
        self.version = *version;
        self.stamp_ns = *stamp_ns;
        self.source.clone_from(source);
        self.person_id = *person_id;
        self.joints.clone_from(joints);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kept_status_equals_the_last_one_given() {
        let mut a = ControllerStatus {
            version: 1,
            seq: 3,
            stamp_ns: 7,
            method: protocol::Method::Vf,
            params_rev: 2,
            critical: Vec::new(),
            min_distance_m: 0.5,
            tracking_error: 0.01,
            aborted: false,
            stale_perception: true,
            compute_time_ns: 9,
            dropped: vec![
                protocol::DropCount { topic: "a".into(), count: 1, last_reason: "x".into() },
                protocol::DropCount { topic: "b".into(), count: 2, last_reason: "y".into() },
            ],
            obstacles: 4,
            obstacles_stamp_ns: 5,
            solver_failures: 6,
        };
        let mut kept = None;
        keep(&mut kept, &a);
        assert_eq!(kept.as_ref(), Some(&a));
        a.dropped.truncate(1);
        a.dropped[0].topic = "c".into();
        a.seq = 4;
        keep(&mut kept, &a);
        assert_eq!(kept.as_ref(), Some(&a), "shorter drop list, another topic");
        a.dropped.push(protocol::DropCount { topic: "d".into(), count: 9, last_reason: "z".into() });
        a.dropped.push(protocol::DropCount { topic: "e".into(), count: 9, last_reason: "z".into() });
        keep(&mut kept, &a);
        assert_eq!(kept.as_ref(), Some(&a), "longer drop list");
    }
}
