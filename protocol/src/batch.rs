//! Batches for watchers: the states, commands, controller statuses, task targets and
//! contacts of the last ~0.1 s in one message.
//!
//! The state and command topics are the control path: every subscriber to them is one more
//! delivery in the publisher's step (measured: the 1 kHz loop's p50 rose by 44 µs with the
//! viewer bridge subscribed to both, by 17 µs without them; BENCHMARKS.md). A watcher that
//! needs every message but not at once (the viewer bridge) takes them from the batch topics
//! instead ([`crate::arm::STATE_BATCH`], [`crate::arm::COMMAND_BATCH`],
//! [`crate::arm::STATUS_BATCH`], [`crate::arm::TARGET_BATCH`],
//! [`crate::cell::CONTACTS_BATCH`]), which their publishers fill as they publish and send a
//! few times a second.

use serde::{Deserialize, Serialize};

use crate::{
    ArmCommand, ArmState, Contacts, ControllerStatus, Message, SCHEMA_VERSION, TaskTargetMsg, ValidationError,
};

/// Most messages in one batch (4 s at 1 kHz).
pub const MAX_BATCH: usize = 4096;

/// Messages of one topic in the order published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Batch<M> {
    /// Schema version.
    pub version: u16,
    /// The messages, oldest first.
    pub items: Vec<M>,
}

impl<M> Batch<M> {
    /// A batch of `items`.
    pub fn new(items: Vec<M>) -> Self {
        Self { version: SCHEMA_VERSION, items }
    }
}

impl<M: Message> Batch<M> {
    fn check(&self) -> Result<(), ValidationError> {
        if self.items.len() > MAX_BATCH {
            return Err(ValidationError::new("items", format!("{} entries, at most {MAX_BATCH}", self.items.len())));
        }
        for (i, m) in self.items.iter().enumerate() {
            m.validate().map_err(|e| ValidationError::new(format!("items[{i}].{}", e.field), e.problem))?;
            if m.version() != SCHEMA_VERSION {
                return Err(ValidationError::new(
                    format!("items[{i}].version"),
                    format!("{}, expected {SCHEMA_VERSION}", m.version()),
                ));
            }
        }
        Ok(())
    }
}

crate::messages::message!(Batch<ArmState>, "veer.StateBatch");
crate::messages::message!(Batch<ArmCommand>, "veer.CommandBatch");
crate::messages::message!(Batch<ControllerStatus>, "veer.StatusBatch");
crate::messages::message!(Batch<TaskTargetMsg>, "veer.TargetBatch");
crate::messages::message!(Batch<Contacts>, "veer.ContactsBatch");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DecodeError, decode, encode};

    fn state(seq: u64) -> ArmState {
        ArmState {
            version: SCHEMA_VERSION,
            seq,
            stamp_ns: seq * 1000,
            q_rad: vec![0.1; 4],
            qd_rad_s: vec![0.0; 4],
            tau_nm: vec![0.0; 4],
            bumpers: vec![],
            contact_points_m: vec![],
            held: false,
        }
    }

    #[test]
    fn a_batch_round_trips_and_its_items_are_checked() {
        let b = Batch::new((0..100).map(state).collect());
        assert_eq!(decode::<Batch<ArmState>>(&encode(&b)), Ok(b.clone()));
        let mut bad = b.clone();
        bad.items[7].q_rad[2] = f64::NAN;
        match decode::<Batch<ArmState>>(&encode(&bad)) {
            Err(DecodeError::Invalid { source, .. }) => assert_eq!(source.field, "items[7].q_rad[2]"),
            other => panic!("{other:?}"),
        }
        let mut old = b.clone();
        old.items[3].version = SCHEMA_VERSION - 1;
        assert!(decode::<Batch<ArmState>>(&encode(&old)).is_err());
        let big = Batch::new((0..MAX_BATCH as u64 + 1).map(state).collect());
        assert!(decode::<Batch<ArmState>>(&encode(&big)).is_err());
    }
}
