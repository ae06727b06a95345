//! Poses by index, for the metrics that walk the matched poses: a slice, one side of an
//! [`crate::associate::Association`] (read from its trajectory in place), or either seen through an
//! alignment ([`Aligned`], applied on access). The batch metrics read them through this trait so
//! that neither the matched poses nor the aligned estimate is ever copied into a vector of its
//! own: at a million poses each such copy is 96 MB of memory to fault in.

use crate::align::Alignment;
use posegauge_shared::Pose;

/// A sequence of poses by index.
pub trait Poses {
    /// Number of poses.
    fn len(&self) -> usize;

    /// Pose `i` (`i < len()`).
    fn pose(&self, i: usize) -> Pose;

    /// Whether there is no pose.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Poses for [Pose] {
    #[inline]
    fn len(&self) -> usize {
        <[Pose]>::len(self)
    }

    #[inline]
    fn pose(&self, i: usize) -> Pose {
        self[i]
    }
}

impl Poses for Vec<Pose> {
    #[inline]
    fn len(&self) -> usize {
        self.as_slice().len()
    }

    #[inline]
    fn pose(&self, i: usize) -> Pose {
        self[i]
    }
}

/// `poses` with `alignment` applied to each on access ([`Alignment::apply`], the same arithmetic
/// as aligning them all once).
#[derive(Debug, Clone, Copy)]
pub struct Aligned<'a, P> {
    /// The poses before alignment.
    pub poses: P,
    /// The alignment applied to each.
    pub alignment: &'a Alignment,
}

impl<P: Poses> Poses for Aligned<'_, P> {
    #[inline]
    fn len(&self) -> usize {
        self.poses.len()
    }

    #[inline]
    fn pose(&self, i: usize) -> Pose {
        self.alignment.apply(&self.poses.pose(i))
    }
}
