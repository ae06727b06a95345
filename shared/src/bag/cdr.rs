//! CDR decoding of the five ROS 2 message types that carry a pose, by hand: pure, no I/O, no
//! allocation (a `TFMessage` is walked in place by [`TfTransforms`]).
//!
//! ROS 2 serializes messages as plain CDR (OMG XCDR version 1, "CDR_LE"/"CDR_BE"): a 4-byte
//! encapsulation header `00 01 xx xx` (little endian) or `00 00 xx xx` (big endian), the last two
//! bytes options that are ignored, then the fields in declaration order. Every primitive of size
//! `n` is aligned to a multiple of `n` counted from the end of the header (not from the start of
//! the buffer); a `string` is a `uint32` length that counts its terminating NUL, then the bytes;
//! a fixed array (`float64[36]`) is its elements; a sequence is a `uint32` count then its
//! elements. Bytes after the last field (writers pad to 4 or 8) are ignored.
//!
//! Every input is untrusted: the decoders never index out of bounds and never panic; a message
//! that is cut short gives [`CdrError::Truncated`] naming the field and byte offset.

/// Why a message is not a valid CDR message of its type (defined with the other read errors in
/// [`crate::input`], which the bag errors that carry it live in).
pub use crate::input::CdrError;

/// Length of the encapsulation header.
pub const HEADER_LEN: usize = 4;

/// A cursor over one CDR message.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    /// The message after the encapsulation header: alignment counts from its start.
    body: &'a [u8],
    /// Next byte to read in `body`.
    pos: usize,
    little_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// A reader of `message` (encapsulation header included), positioned after the header.
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        let Some((header, body)) = message.split_first_chunk::<HEADER_LEN>() else {
            return Err(CdrError::Truncated {
                field: "encapsulation header",
                offset: 0,
                needed: HEADER_LEN,
                len: message.len(),
            });
        };
        let little_endian = match [header[0], header[1]] {
            [0x00, 0x00] => false,
            [0x00, 0x01] => true,
            id => return Err(CdrError::Encapsulation { id: u16::from_be_bytes(id) }),
        };
        Ok(Self { body, pos: 0, little_endian })
    }

    /// Whether the message is little-endian.
    pub fn little_endian(&self) -> bool {
        self.little_endian
    }

    /// The next `needed` bytes after aligning to `align`, for `field`.
    fn take(&mut self, align: usize, needed: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        let start = self.pos.next_multiple_of(align);
        let truncated = || CdrError::Truncated {
            field,
            offset: HEADER_LEN.saturating_add(start),
            needed,
            len: HEADER_LEN + self.body.len(),
        };
        let end = start.checked_add(needed).ok_or_else(truncated)?;
        let bytes = self.body.get(start..end).ok_or_else(truncated)?;
        self.pos = end;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        let bytes = self.take(N, N, field)?;
        let mut out = [0; N];
        out.copy_from_slice(bytes);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        self.array::<4>(field).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        self.array::<4>(field).map(i32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        self.array::<8>(field).map(f64::from_le_bytes)
    }

    /// `N` consecutive `float64`.
    pub fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// Skips `n` consecutive `float64` (a covariance), checking that they are there.
    pub fn skip_f64s(&mut self, n: usize, field: &'static str) -> Result<(), CdrError> {
        self.take(8, n.saturating_mul(8), field).map(|_| ())
    }

    /// A `string`: its bytes without the terminating NUL (a length of 0 is read as empty, as
    /// some writers emit it).
    pub fn string(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let len = self.u32(field)?;
        let bytes = self.take(1, usize::try_from(len).unwrap_or(usize::MAX), field)?;
        Ok(bytes.strip_suffix(&[0]).unwrap_or(bytes))
    }
}

/// A `builtin_interfaces/msg/Time`, as written (not yet validated).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds; valid values are below 1e9.
    pub nanosec: u32,
}

/// The pose part of a message: a position (or translation) and an orientation quaternion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFields {
    /// `x, y, z`.
    pub translation: [f64; 3],
    /// `x, y, z, w` as written (not normalized).
    pub rotation_xyzw: [f64; 4],
}

/// One pose of a message: its header stamp and frames and the pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose<'a> {
    /// `header.stamp`.
    pub stamp: Time,
    /// `header.frame_id` (bytes, compared exactly).
    pub frame_id: &'a [u8],
    /// `child_frame_id` for `Odometry` and `TransformStamped`; empty for the others.
    pub child_frame_id: &'a [u8],
    /// The pose.
    pub pose: PoseFields,
}

/// The message types posegauge reads poses from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseType {
    /// `nav_msgs/msg/Odometry`: `pose.pose`.
    Odometry,
    /// `geometry_msgs/msg/PoseStamped`: `pose`.
    PoseStamped,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`: `pose.pose`.
    PoseWithCovarianceStamped,
    /// `geometry_msgs/msg/TransformStamped`: `transform` (translation and rotation).
    TransformStamped,
    /// `tf2_msgs/msg/TFMessage`: a sequence of `TransformStamped`, selected by frames.
    TfMessage,
}

impl PoseType {
    /// Every supported type.
    pub const ALL: [PoseType; 5] = [
        PoseType::Odometry,
        PoseType::PoseStamped,
        PoseType::PoseWithCovarianceStamped,
        PoseType::TransformStamped,
        PoseType::TfMessage,
    ];

    /// The ROS 2 type name, `pkg/msg/Type`.
    pub fn name(self) -> &'static str {
        match self {
            PoseType::Odometry => "nav_msgs/msg/Odometry",
            PoseType::PoseStamped => "geometry_msgs/msg/PoseStamped",
            PoseType::PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
            PoseType::TransformStamped => "geometry_msgs/msg/TransformStamped",
            PoseType::TfMessage => "tf2_msgs/msg/TFMessage",
        }
    }

    /// The type of an MCAP schema name: `pkg/msg/Type` (ROS 2) or `pkg/Type`.
    pub fn from_schema_name(name: &str) -> Option<Self> {
        let (package, rest) = name.split_once('/')?;
        let ty = rest.strip_prefix("msg/").unwrap_or(rest);
        PoseType::ALL.into_iter().find(|t| {
            let (p, r) = t.name().split_once('/').unwrap_or_default();
            p == package && r.strip_prefix("msg/") == Some(ty)
        })
    }

    /// Field paths of the translation and the rotation in a message of this type (for errors).
    pub fn pose_fields(self) -> (&'static str, &'static str) {
        match self {
            PoseType::Odometry | PoseType::PoseWithCovarianceStamped => ("pose.pose.position", "pose.pose.orientation"),
            PoseType::PoseStamped => ("pose.position", "pose.orientation"),
            PoseType::TransformStamped | PoseType::TfMessage => ("transform.translation", "transform.rotation"),
        }
    }
}

fn header<'a>(r: &mut CdrReader<'a>) -> Result<(Time, &'a [u8]), CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok((Time { sec, nanosec }, frame_id))
}

fn pose(r: &mut CdrReader<'_>, position: &'static str, orientation: &'static str) -> Result<PoseFields, CdrError> {
    Ok(PoseFields { translation: r.f64s(position)?, rotation_xyzw: r.f64s(orientation)? })
}

fn transform_stamped<'a>(r: &mut CdrReader<'a>) -> Result<StampedPose<'a>, CdrError> {
    let (stamp, frame_id) = header(r)?;
    let child_frame_id = r.string("child_frame_id")?;
    let pose = pose(r, "transform.translation", "transform.rotation")?;
    Ok(StampedPose { stamp, frame_id, child_frame_id, pose })
}

/// Decodes a message of one of the single-pose types (every type but [`PoseType::TfMessage`],
/// which [`tf_transforms`] walks). The whole message is checked to be there, covariances and
/// twist included, although only the pose is returned.
pub fn decode_single(ty: PoseType, message: &[u8]) -> Result<StampedPose<'_>, CdrError> {
    let mut r = CdrReader::new(message)?;
    match ty {
        PoseType::Odometry => {
            let (stamp, frame_id) = header(&mut r)?;
            let child_frame_id = r.string("child_frame_id")?;
            let pose = pose(&mut r, "pose.pose.position", "pose.pose.orientation")?;
            r.skip_f64s(36, "pose.covariance")?;
            r.skip_f64s(6, "twist.twist")?;
            r.skip_f64s(36, "twist.covariance")?;
            Ok(StampedPose { stamp, frame_id, child_frame_id, pose })
        }
        PoseType::PoseStamped | PoseType::PoseWithCovarianceStamped => {
            let (stamp, frame_id) = header(&mut r)?;
            let (position, orientation) = ty.pose_fields();
            let pose = pose(&mut r, position, orientation)?;
            if ty == PoseType::PoseWithCovarianceStamped {
                r.skip_f64s(36, "pose.covariance")?;
            }
            Ok(StampedPose { stamp, frame_id, child_frame_id: &[], pose })
        }
        PoseType::TransformStamped => transform_stamped(&mut r),
        // A caller error, not an input error; answered as a bad message rather than a panic.
        PoseType::TfMessage => Err(CdrError::Truncated { field: "a single pose", offset: 0, needed: 0, len: 0 }),
    }
}

/// The transforms of a `tf2_msgs/msg/TFMessage`, decoded one at a time in place.
#[derive(Debug, Clone)]
pub struct TfTransforms<'a> {
    reader: CdrReader<'a>,
    remaining: u32,
    failed: bool,
}

impl TfTransforms<'_> {
    /// Transforms not yet decoded.
    pub fn remaining(&self) -> u32 {
        self.remaining
    }
}

/// Starts walking a `TFMessage`: reads the sequence length; [`TfTransforms`] yields each
/// `TransformStamped`, and ends after the first error.
pub fn tf_transforms(message: &[u8]) -> Result<TfTransforms<'_>, CdrError> {
    let mut reader = CdrReader::new(message)?;
    let remaining = reader.u32("transforms (sequence length)")?;
    Ok(TfTransforms { reader, remaining, failed: false })
}

impl<'a> Iterator for TfTransforms<'a> {
    type Item = Result<StampedPose<'a>, CdrError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.remaining == 0 || self.failed {
            return None;
        }
        self.remaining -= 1;
        let item = transform_stamped(&mut self.reader);
        self.failed = item.is_err();
        Some(item)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Builds CDR by hand, aligning relative to the end of the header as the spec says.
    struct Writer {
        out: Vec<u8>,
        little: bool,
    }

    impl Writer {
        fn new(little: bool) -> Self {
            Self { out: vec![0x00, u8::from(little), 0x00, 0x00], little }
        }
        fn align(&mut self, n: usize) {
            while (self.out.len() - HEADER_LEN) % n != 0 {
                self.out.push(0xAA); // padding bytes are never read
            }
        }
        fn bytes<const N: usize>(&mut self, mut b: [u8; N]) {
            self.align(N);
            if !self.little {
                b.reverse();
            }
            self.out.extend_from_slice(&b);
        }
        fn u32(&mut self, v: u32) {
            self.bytes(v.to_le_bytes());
        }
        fn i32(&mut self, v: i32) {
            self.bytes(v.to_le_bytes());
        }
        fn f64(&mut self, v: f64) {
            self.bytes(v.to_le_bytes());
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.out.extend_from_slice(s.as_bytes());
            self.out.push(0);
        }
        fn header(&mut self, sec: i32, nanosec: u32, frame: &str) {
            self.i32(sec);
            self.u32(nanosec);
            self.string(frame);
        }
        fn f64s(&mut self, v: &[f64]) {
            for &x in v {
                self.f64(x);
            }
        }
    }

    const T: [f64; 3] = [1.5, -2.25, 1e-300];
    const Q: [f64; 4] = [0.1, -0.2, 0.3, 0.9];

    fn odometry(little: bool, frame: &str) -> Vec<u8> {
        let mut w = Writer::new(little);
        w.header(-7, 999_999_999, frame);
        w.string("base");
        w.f64s(&T);
        w.f64s(&Q);
        w.f64s(&[0.5; 36]);
        w.f64s(&[0.25; 6]);
        w.f64s(&[0.5; 36]);
        w.out
    }

    fn tf(little: bool) -> Vec<u8> {
        let mut w = Writer::new(little);
        w.u32(2);
        for (k, (parent, child)) in [("map", "odom"), ("odom.x", "base/link")].into_iter().enumerate() {
            w.header(k as i32, 5, parent);
            w.string(child);
            w.f64s(&T);
            w.f64s(&Q);
        }
        w.out
    }

    #[test]
    fn odometry_decodes_the_same_in_both_byte_orders_with_alignment_after_the_header() {
        // Frame names of 1..=9 bytes move every later field through every alignment offset.
        for frame in ["w", "wo", "wor", "worl", "world", "world1", "world12", "world123", "world1234"] {
            for little in [true, false] {
                let bytes = odometry(little, frame);
                let p = decode_single(PoseType::Odometry, &bytes).unwrap_or_else(|e| panic!("{frame} {little}: {e}"));
                assert_eq!(p.stamp, Time { sec: -7, nanosec: 999_999_999 });
                assert_eq!((p.frame_id, p.child_frame_id), (frame.as_bytes(), &b"base"[..]));
                assert_eq!(p.pose, PoseFields { translation: T, rotation_xyzw: Q });
            }
        }
    }

    #[test]
    fn alignment_counts_from_the_end_of_the_header_not_the_buffer_start() {
        // frame "ab": header 4 + sec 4 + nanosec 4 + len 4 + "ab\0" 3 = body offset 15, so the
        // first f64 of PoseStamped sits at body offset 16 (buffer offset 20), not buffer offset 24.
        let mut w = Writer::new(true);
        w.header(1, 2, "ab");
        w.f64s(&T);
        w.f64s(&Q);
        assert_eq!(w.out.len(), HEADER_LEN + 16 + 56);
        let p = decode_single(PoseType::PoseStamped, &w.out).expect("valid");
        assert_eq!(p.pose.translation, T);
    }

    #[test]
    fn every_single_pose_type_decodes_its_pose() {
        for little in [true, false] {
            let mut w = Writer::new(little);
            w.header(3, 4, "map");
            w.f64s(&T);
            w.f64s(&Q);
            let pose_stamped = w.out.clone();
            w.f64s(&[1.0; 36]);
            let with_covariance = w.out;
            let mut w = Writer::new(little);
            w.header(3, 4, "map");
            w.string("child");
            w.f64s(&T);
            w.f64s(&Q);
            let transform = w.out;
            for (ty, bytes, child) in [
                (PoseType::PoseStamped, &pose_stamped, &b""[..]),
                (PoseType::PoseWithCovarianceStamped, &with_covariance, b""),
                (PoseType::TransformStamped, &transform, b"child"),
            ] {
                let p = decode_single(ty, bytes).unwrap_or_else(|e| panic!("{ty:?}: {e}"));
                assert_eq!((p.stamp.sec, p.stamp.nanosec, p.frame_id, p.child_frame_id), (3, 4, &b"map"[..], child));
                assert_eq!(p.pose, PoseFields { translation: T, rotation_xyzw: Q }, "{ty:?}");
            }
        }
    }

    #[test]
    fn tf_message_yields_each_transform_with_its_frames() {
        for little in [true, false] {
            let bytes = tf(little);
            let all: Vec<_> = tf_transforms(&bytes).expect("header").collect::<Result<_, _>>().expect("valid");
            assert_eq!(all.len(), 2);
            assert_eq!((all[0].frame_id, all[0].child_frame_id), (&b"map"[..], &b"odom"[..]));
            assert_eq!((all[1].frame_id, all[1].child_frame_id), (&b"odom.x"[..], &b"base/link"[..]));
            assert_eq!(all[1].stamp, Time { sec: 1, nanosec: 5 });
            assert!(all.iter().all(|p| p.pose == PoseFields { translation: T, rotation_xyzw: Q }));
        }
    }

    #[test]
    fn a_message_cut_at_any_byte_is_an_error_never_a_panic() {
        let messages = [
            (PoseType::Odometry, odometry(true, "world")),
            (PoseType::Odometry, odometry(false, "w")),
            (PoseType::TfMessage, tf(true)),
            (PoseType::TfMessage, tf(false)),
        ];
        for (ty, bytes) in &messages {
            for cut in 0..bytes.len() {
                let short = &bytes[..cut];
                let result = match ty {
                    PoseType::TfMessage => {
                        tf_transforms(short).and_then(|t| t.collect::<Result<Vec<_>, _>>()).map(|_| ())
                    }
                    _ => decode_single(*ty, short).map(|_| ()),
                };
                let e = result.expect_err("a cut message");
                assert!(matches!(e, CdrError::Truncated { .. }), "{ty:?} cut at {cut}: {e:?}");
            }
        }
    }

    #[test]
    fn corrupt_lengths_and_headers_are_errors() {
        // A string length of u32::MAX.
        let mut w = Writer::new(true);
        w.i32(0);
        w.u32(0);
        w.u32(u32::MAX);
        let e = decode_single(PoseType::PoseStamped, &w.out).expect_err("huge string");
        assert!(
            matches!(e, CdrError::Truncated { field: "header.frame_id", needed, .. } if needed == u32::MAX as usize)
        );
        assert!(e.to_string().contains("header.frame_id needs 4294967295 bytes at byte 16"), "{e}");
        // A transform count far beyond the data ends at the first missing transform.
        let mut w = Writer::new(false);
        w.u32(u32::MAX);
        let mut it = tf_transforms(&w.out).expect("header");
        assert_eq!(it.remaining(), u32::MAX);
        assert!(matches!(it.next(), Some(Err(CdrError::Truncated { .. }))));
        assert!(it.next().is_none());
        // XCDR2 and zstd-compressed data are not plain CDR.
        for (bytes, id) in [([0x00, 0x07, 0, 0], 0x0007), ([0x28, 0xB5, 0x2F, 0xFD], 0x28B5)] {
            let e = decode_single(PoseType::PoseStamped, &bytes).expect_err("not CDR");
            assert_eq!(e, CdrError::Encapsulation { id });
        }
        // An empty string written with length 0 reads as empty.
        let mut w = Writer::new(true);
        w.i32(0);
        w.u32(0);
        w.u32(0);
        w.f64s(&T);
        w.f64s(&Q);
        assert_eq!(decode_single(PoseType::PoseStamped, &w.out).expect("valid").frame_id, b"");
    }

    #[test]
    fn schema_names_are_accepted_with_and_without_msg() {
        for ty in PoseType::ALL {
            assert_eq!(PoseType::from_schema_name(ty.name()), Some(ty));
            assert_eq!(PoseType::from_schema_name(&ty.name().replace("/msg/", "/")), Some(ty));
        }
        for name in ["nav_msgs/msg/Path", "Odometry", "nav_msgs/srv/Odometry", "geometry_msgs/msg/Pose", ""] {
            assert_eq!(PoseType::from_schema_name(name), None, "{name}");
        }
    }
}
