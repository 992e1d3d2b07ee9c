//! Messages by name, for tools that carry bytes they did not make (the MCAP recorder and
//! replay): which message type a key carries, and the check of bytes against a type named
//! at run time.

use crate::{
    ArmCommand, ArmState, CameraDetections, CameraImage, Contacts, ControllerStatus, DecodeError, Message, ObstacleSet,
    Skeleton, TaskTargetMsg, decode,
};

/// Every message type's name (`Message::TYPE_NAME`), the MCAP schema names.
pub const TYPE_NAMES: [&str; 9] = [
    ObstacleSet::TYPE_NAME,
    Skeleton::TYPE_NAME,
    TaskTargetMsg::TYPE_NAME,
    ArmState::TYPE_NAME,
    ArmCommand::TYPE_NAME,
    ControllerStatus::TYPE_NAME,
    Contacts::TYPE_NAME,
    CameraImage::TYPE_NAME,
    CameraDetections::TYPE_NAME,
];

/// The message type a key `veer/<cell>/<suffix>` carries, by name: a recorded topic's of
/// the topic table ([`crate::TOPICS`]); `None` for any other key.
pub fn type_of_key(key: &str) -> Option<&'static str> {
    crate::topic::of_key(key).filter(|t| t.recorded).map(|t| t.type_name)
}

fn stamp<M: Message>(bytes: &[u8], f: fn(&M) -> u64) -> Result<u64, DecodeError> {
    decode::<M>(bytes).map(|m| f(&m))
}

/// Decode and validate `bytes` as the message type `type_name`; its stamp (ns).
pub fn check_named(type_name: &str, bytes: &[u8]) -> Result<u64, DecodeError> {
    match type_name {
        n if n == ObstacleSet::TYPE_NAME => stamp::<ObstacleSet>(bytes, |m| m.stamp_ns),
        n if n == Skeleton::TYPE_NAME => stamp::<Skeleton>(bytes, |m| m.stamp_ns),
        n if n == TaskTargetMsg::TYPE_NAME => stamp::<TaskTargetMsg>(bytes, |m| m.stamp_ns),
        n if n == ArmState::TYPE_NAME => stamp::<ArmState>(bytes, |m| m.stamp_ns),
        n if n == ArmCommand::TYPE_NAME => stamp::<ArmCommand>(bytes, |m| m.stamp_ns),
        n if n == ControllerStatus::TYPE_NAME => stamp::<ControllerStatus>(bytes, |m| m.stamp_ns),
        n if n == Contacts::TYPE_NAME => stamp::<Contacts>(bytes, |m| m.stamp_ns),
        n if n == CameraImage::TYPE_NAME => stamp::<CameraImage>(bytes, |m| m.stamp_ns),
        n if n == CameraDetections::TYPE_NAME => stamp::<CameraDetections>(bytes, |m| m.stamp_ns),
        other => Err(DecodeError::UnknownType(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_their_types_and_bytes_are_checked_by_name() {
        assert_eq!(type_of_key("veer/lab/arm/left/target"), Some("veer.TaskTarget"));
        assert_eq!(type_of_key("veer/lab/perception/skeleton"), Some("veer.Skeleton"));
        assert_eq!(type_of_key("veer/lab/health/sim"), None);
        assert_eq!(type_of_key("other/lab/sim/contacts"), None);
        let t = TaskTargetMsg::new(42, crate::TargetKind::None);
        assert_eq!(check_named("veer.TaskTarget", &crate::encode(&t)), Ok(42));
        assert!(matches!(check_named("veer.ArmState", &crate::encode(&t)), Err(DecodeError::Malformed { .. })));
        assert_eq!(check_named("foo.Bar", &[]), Err(DecodeError::UnknownType("foo.Bar".into())));
        assert_eq!(type_of_key("veer/lab/arm/left/batch/state"), None, "batches are not recorded");
    }

    #[test]
    fn every_recorded_topic_of_the_table_has_its_type_here() {
        let mut recorded: Vec<&str> = crate::TOPICS.iter().filter(|t| t.recorded).map(|t| t.type_name).collect();
        recorded.sort_unstable();
        recorded.dedup();
        let mut named = TYPE_NAMES.to_vec();
        named.sort_unstable();
        assert_eq!(recorded, named, "TYPE_NAMES and the topic table's recorded types");
        for name in TYPE_NAMES {
            // Known to the check by name: empty bytes are malformed, not of an unknown type.
            assert!(matches!(check_named(name, &[]), Err(DecodeError::Malformed { .. })), "{name}");
        }
    }
}
