//! The messages of the topic as pose rows: the channel's type, the `TFMessage` transforms that
//! match a frame pair, and each pose with the input rules applied.

use nalgebra::Vector3;

use super::cdr::{self, CdrError, PoseType, StampedPose};
use super::scan::{ChannelInfo, lossy};
use super::{BagStamps, Candidate};
use crate::input::builder::{TrajectoryBuilder, unit_quaternion_pose};
use crate::input::{BagErrorKind, FramePairs, ReadError, ReadErrorKind, RowKind};
use crate::time::NANOS_PER_SEC;

/// Frame pairs remembered for error messages (a bound on memory for hostile `/tf` topics).
pub(super) const MAX_FRAME_PAIRS: usize = 256;

pub(super) fn new_builder(sort: bool) -> TrajectoryBuilder {
    TrajectoryBuilder::new(sort, RowKind::Message)
}

/// The pose type of a channel, or why it has none.
pub(super) fn channel_type(channel: &ChannelInfo) -> Result<PoseType, BagErrorKind> {
    let type_name = channel.type_name.as_deref().unwrap_or("(no schema)");
    let ty = PoseType::from_schema_name(type_name)
        .ok_or_else(|| BagErrorKind::UnsupportedType { type_name: type_name.to_owned() })?;
    if channel.encoding != "cdr" {
        return Err(BagErrorKind::UnsupportedEncoding { encoding: channel.encoding.clone() });
    }
    Ok(ty)
}

/// A CDR failure as a bag error, recognizing zstd-compressed messages.
pub(super) fn cdr_error(ty: PoseType, data: &[u8], error: CdrError) -> BagErrorKind {
    if data.starts_with(&[0x28, 0xB5, 0x2F, 0xFD]) {
        BagErrorKind::MessageCompressed
    } else {
        BagErrorKind::Cdr { type_name: ty.name(), error }
    }
}

/// One `TFMessage` to match against the candidate frame pairs.
pub(super) struct TfVisit<'a> {
    /// 1-based index of the message within the topic.
    pub(super) index: u64,
    pub(super) log_time_ns: u64,
    pub(super) data: &'a [u8],
    pub(super) stamps: BagStamps,
}

/// Adds the transforms of one `TFMessage` that match each candidate frame pair to it, and
/// remembers the frame pairs seen (for messages).
pub(super) fn visit_tf(
    message: &TfVisit<'_>,
    candidates: &mut [Candidate<'_>],
    pairs: &mut FramePairs,
    at: &dyn Fn(ReadErrorKind) -> ReadError,
) -> Result<(), ReadError> {
    let ty = PoseType::TfMessage;
    let data = message.data;
    let transforms = cdr::tf_transforms(data).map_err(|error| at(cdr_error(ty, data, error).into()))?;
    // With one reading an error is final at once; with several it waits for the end, where the
    // reading that matches is chosen.
    let immediate = candidates.len() == 1;
    for (k, transform) in transforms.enumerate() {
        let transform = transform.map_err(|error| at(cdr_error(ty, data, error).into()))?;
        if pairs.0.len() < MAX_FRAME_PAIRS {
            let pair = (lossy(transform.frame_id), lossy(transform.child_frame_id));
            pairs.0.insert(pair);
        }
        for c in candidates.iter_mut() {
            if c.error.is_some()
                || transform.frame_id != c.parent.as_bytes()
                || transform.child_frame_id != c.child.as_bytes()
            {
                continue;
            }
            c.matched += 1;
            let pushed = sample(ty, &transform, Some(k), message.stamps, message.log_time_ns)
                .and_then(|(stamp, pose, norm)| c.builder.push(message.index, Some(stamp), pose, Some(norm)));
            if let Err(kind) = pushed {
                let error = at(kind);
                if immediate {
                    return Err(error);
                }
                c.error = Some(error);
            }
        }
    }
    Ok(())
}

/// `(stamp, pose, quaternion norm)` of a decoded pose, with the input rules applied. `transform`
/// is the index of the transform within a `TFMessage` (for field names).
pub(super) fn sample(
    ty: PoseType,
    pose: &StampedPose<'_>,
    transform: Option<usize>,
    stamps: BagStamps,
    log_time_ns: u64,
) -> Result<(i64, crate::Pose, f64), ReadErrorKind> {
    let (position, orientation) = ty.pose_fields();
    let fields = pose.pose.translation.iter().zip(["x", "y", "z"]).map(|(v, axis)| (*v, position, axis));
    let rotation = pose.pose.rotation_xyzw.iter().zip(["x", "y", "z", "w"]).map(|(v, axis)| (*v, orientation, axis));
    if let Some((value, prefix, axis)) = fields.chain(rotation).find(|(v, _, _)| !v.is_finite()) {
        let field = match transform {
            Some(k) => format!("transforms[{k}].{prefix}.{axis}"),
            None => format!("{prefix}.{axis}"),
        };
        return Err(BagErrorKind::NonFinite { field, value }.into());
    }
    let stamp_ns = match stamps {
        BagStamps::Header => {
            let cdr::Time { sec, nanosec } = pose.stamp;
            if i64::from(nanosec) >= NANOS_PER_SEC {
                return Err(BagErrorKind::Nanosec { nanosec }.into());
            }
            // |sec| < 2^31, so this is within ±2.2e18 ns: no overflow.
            i64::from(sec) * NANOS_PER_SEC + i64::from(nanosec)
        }
        BagStamps::Log => i64::try_from(log_time_ns).map_err(|_| BagErrorKind::LogTimeOutOfRange { log_time_ns })?,
    };
    let [tx, ty_, tz] = pose.pose.translation;
    let (pose, norm) = unit_quaternion_pose(Vector3::new(tx, ty_, tz), pose.pose.rotation_xyzw)?;
    Ok((stamp_ns, pose, norm))
}
