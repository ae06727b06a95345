//! What every trajectory reader shares, below both [`crate::formats`] (text files) and
//! [`crate::bag`] (ROS 2 bags): the format names, the errors ([`ReadError`], with the bag's
//! [`BagErrorKind`]), and the row checks of METRICS.md section 0 (`builder`: stamp order, the
//! stamp bound, quaternion norms, duplicate stamps). The dependency is one-way:
//! `formats → bag → input` and `formats → input`; nothing here imports either reader.
//!
//! The public paths of these items are the readers' (`formats::ReadError`, `formats::Format`,
//! `bag::BagErrorKind`, …), which re-export them.

mod bag_error;
pub(crate) mod builder;
mod error;

pub use bag_error::{BagErrorKind, CdrError, FramePairs, TopicList};
pub use error::{BagPlace, ReadError, ReadErrorKind, RowKind};

use std::fmt;
use std::str::FromStr;

/// A trajectory file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// TUM RGB-D: `timestamp tx ty tz qx qy qz qw`, whitespace-separated, stamps in seconds.
    Tum,
    /// KITTI odometry: the 3×4 matrix `[R | t]` row-major, 12 numbers a line, no stamps.
    Kitti,
    /// EuRoC csv: `timestamp[ns], px, py, pz, qw, qx, qy, qz, ...`, comma-separated.
    Euroc,
}

impl Format {
    /// Every format, in the order the command line lists them.
    pub const ALL: [Format; 3] = [Format::Tum, Format::Kitti, Format::Euroc];

    /// The command-line name: `"tum"`, `"kitti"` or `"euroc"`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Tum => "tum",
            Format::Kitti => "kitti",
            Format::Euroc => "euroc",
        }
    }

    /// Whether rows of this format carry their own stamps (KITTI rows do not).
    pub fn has_stamps(self) -> bool {
        !matches!(self, Format::Kitti)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A format name that is none of `tum`, `kitti` and `euroc`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown trajectory format {0:?} (expected tum, kitti or euroc)")]
pub struct ParseFormatError(pub String);

impl FromStr for Format {
    type Err = ParseFormatError;

    /// Parses a command-line format name, ignoring ASCII case.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Format::ALL.into_iter().find(|f| f.name().eq_ignore_ascii_case(s)).ok_or_else(|| ParseFormatError(s.to_owned()))
    }
}

/// File-name order with digit runs compared as numbers: `b_2` < `b_10` (the files of a bag
/// folder, the trials in an estimate folder).
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return std::cmp::Ordering::Equal,
            (None, Some(_)) => return std::cmp::Ordering::Less,
            (Some(_), None) => return std::cmp::Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let run = |s: &[u8]| s.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (run(a), run(b));
                let (da, db) = (&a[..na], &b[..nb]);
                let trim = |d: &[u8]| {
                    let zeros = d.iter().take_while(|&&c| c == b'0').count();
                    d.len() - zeros
                };
                // More significant digits is larger; then digit by digit; then fewer zeros first.
                let order = trim(da).cmp(&trim(db)).then_with(|| da[na - trim(da)..].cmp(&db[nb - trim(db)..]));
                let order = order.then_with(|| na.cmp(&nb));
                if order != std::cmp::Ordering::Equal {
                    return order;
                }
                (a, b) = (&a[na..], &b[nb..]);
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                (a, b) = (&a[1..], &b[1..]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_names_round_trip_through_from_str() {
        for format in Format::ALL {
            assert_eq!(format.name().parse::<Format>(), Ok(format));
            assert_eq!(format.to_string(), format.name());
        }
        assert_eq!("EuRoC".parse::<Format>(), Ok(Format::Euroc));
    }

    #[test]
    fn unknown_format_name_is_rejected_listing_the_choices() {
        let e = "csv".parse::<Format>().expect_err("csv is no format");
        assert_eq!(e.to_string(), r#"unknown trajectory format "csv" (expected tum, kitti or euroc)"#);
    }

    #[test]
    fn natural_order_compares_digit_runs_as_numbers() {
        let mut names = ["x10", "x9", "x", "x09", "y1", "x1a", "x1", "10", "9"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["9", "10", "x", "x1", "x1a", "x9", "x09", "x10", "y1"]);
    }
}
