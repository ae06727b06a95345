//! The bounded ring buffer every per-sample buffer of the stream engine and the health monitor
//! uses.

/// A first-in first-out ring of at most `N` values, its capacity in its type (copper's
/// `ConstTransformBuffer<T, N>` pattern of STYLE.md), its storage allocated once, straight on the
/// heap, when it is built. The large buffers use it instead of `heapless::Deque`, whose only
/// constructor returns the whole buffer by value: an unoptimized build copies a 900 KiB
/// `Box<Deque<_, 8192>>` through the stack about three times on its way to the heap, more than a
/// spawned thread's 2 MiB stack (measured). Never allocates after construction, never panics.
#[derive(Debug, Clone)]
pub(crate) struct Ring<T: Copy, const N: usize> {
    slots: Box<[T; N]>,
    head: usize,
    len: usize,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    /// An empty ring; `fill` only initializes the unused slots.
    pub(crate) fn new(fill: T) -> Self {
        const { assert!(N > 0, "a ring holds at least one value") };
        let slots: Box<[T]> = vec![fill; N].into_boxed_slice();
        let slots: Box<[T; N]> = match slots.try_into() {
            Ok(array) => array,
            Err(_) => unreachable!("a boxed slice of N values converts to [T; N]"),
        };
        Self { slots, head: 0, len: 0 }
    }

    #[inline]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub(crate) fn is_full(&self) -> bool {
        self.len == N
    }

    pub(crate) fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// The `i`-th value from the front.
    #[inline]
    pub(crate) fn get(&self, i: usize) -> Option<&T> {
        (i < self.len).then(|| &self.slots[(self.head + i) % N])
    }

    #[inline]
    pub(crate) fn front(&self) -> Option<&T> {
        self.get(0)
    }

    /// The newest value.
    #[inline]
    pub(crate) fn back(&self) -> Option<&T> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    /// Appends `value`, or gives it back when the ring is full.
    #[inline]
    pub(crate) fn push_back(&mut self, value: T) -> Result<(), T> {
        if self.is_full() {
            return Err(value);
        }
        self.slots[(self.head + self.len) % N] = value;
        self.len += 1;
        Ok(())
    }

    /// Appends `value`, first dropping the oldest value when the ring is full; returns the
    /// value dropped.
    #[inline]
    pub(crate) fn push_evicting(&mut self, value: T) -> Option<T> {
        let old = if self.is_full() { self.pop_front() } else { None };
        let _ = self.push_back(value);
        old
    }

    #[inline]
    pub(crate) fn pop_front(&mut self) -> Option<T> {
        if self.is_empty() {
            return None;
        }
        let value = self.slots[self.head];
        self.head = (self.head + 1) % N;
        self.len -= 1;
        Some(value)
    }

    /// Front to back.
    pub(crate) fn iter(&self) -> impl DoubleEndedIterator<Item = &T> + ExactSizeIterator + '_ {
        (0..self.len).map(move |i| &self.slots[(self.head + i) % N])
    }

    /// Applies `f` to every value, front to back.
    pub(crate) fn for_each_mut(&mut self, mut f: impl FnMut(&mut T)) {
        for i in 0..self.len {
            f(&mut self.slots[(self.head + i) % N]);
        }
    }
}

/// A value with a stamp, kept in a [`StampRing`].
pub(crate) trait Stamped: Copy {
    fn stamp_ns(&self) -> i64;
}

/// A [`Ring`] of stamped values that counts how many of its newest values are in stamp order
/// (non-decreasing): the windowed searches back from the newest value, which the health monitor
/// runs on every sample, then take a binary search over those instead of a walk through the
/// window (at 1 kHz a 0.5 s window is 500 values, most of the live update's time). The answers
/// are the walk's, exactly: values before the ordered run (a stream that went back in time) are
/// still walked.
#[derive(Debug, Clone)]
pub(crate) struct StampRing<T: Stamped, const N: usize> {
    ring: Ring<T, N>,
    /// How many of the newest values are in stamp order (0 when empty).
    ordered: usize,
}

impl<T: Stamped, const N: usize> StampRing<T, N> {
    /// An empty ring; `fill` only initializes the unused slots.
    pub(crate) fn new(fill: T) -> Self {
        Self { ring: Ring::new(fill), ordered: 0 }
    }

    /// The newest value.
    #[inline]
    pub(crate) fn back(&self) -> Option<&T> {
        self.ring.back()
    }

    /// Appends `value`, first dropping the oldest value when the ring is full.
    #[inline]
    pub(crate) fn push_evicting(&mut self, value: T) {
        let in_order = self.ring.back().is_some_and(|b| b.stamp_ns() <= value.stamp_ns());
        self.ring.push_evicting(value);
        self.ordered = if in_order { (self.ordered + 1).min(self.ring.len()) } else { 1 };
    }

    fn stamp(&self, i: usize) -> i64 {
        self.ring.get(i).map_or(i64::MAX, Stamped::stamp_ns)
    }

    /// The first index of the ordered run at which `pred` (false, then true along it) holds.
    fn partition(&self, pred: impl Fn(i64) -> bool) -> usize {
        let (mut lo, mut hi) = (self.ring.len() - self.ordered, self.ring.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if pred(self.stamp(mid)) {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        lo
    }

    /// `iter().rev().find(|v| older(v.stamp_ns()))`: the newest value whose stamp passes
    /// `older`, which must hold for every stamp smaller than one it holds for (e.g. at least a
    /// delta before some time).
    pub(crate) fn newest_where(&self, older: impl Fn(i64) -> bool) -> Option<&T> {
        let start = self.ring.len() - self.ordered;
        let first_newer = self.partition(|s| !older(s));
        if first_newer > start {
            return self.ring.get(first_newer - 1);
        }
        (0..start).rev().filter_map(|i| self.ring.get(i)).find(|v| older(v.stamp_ns()))
    }

    /// Index of the oldest value of `iter().rev().take_while(|v| recent(v.stamp_ns()))`: the
    /// values back from the newest whose stamps pass `recent`, which must hold for every stamp
    /// larger than one it holds for (e.g. less than a window before some time).
    fn oldest_recent(&self, recent: impl Fn(i64) -> bool) -> usize {
        let start = self.ring.len() - self.ordered;
        let first_recent = self.partition(&recent);
        if first_recent > start {
            return first_recent;
        }
        start - (0..start).rev().take_while(|&i| recent(self.stamp(i))).count()
    }

    /// `iter().rev().take_while(|v| recent(v.stamp_ns()))`, newest first: `recent` must hold for
    /// every stamp larger than one it holds for (e.g. less than a window before some time).
    pub(crate) fn newest_while(&self, recent: impl Fn(i64) -> bool) -> impl Iterator<Item = &T> + '_ {
        (self.oldest_recent(recent)..self.ring.len()).rev().filter_map(|i| self.ring.get(i))
    }

    /// How many values [`StampRing::newest_while`] gives, without visiting them.
    pub(crate) fn count_while(&self, recent: impl Fn(i64) -> bool) -> usize {
        self.ring.len() - self.oldest_recent(recent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use posegauge_shared::rng::SplitMix64;

    #[derive(Debug, Clone, Copy, PartialEq)]
    struct At(i64, u32);

    impl Stamped for At {
        fn stamp_ns(&self) -> i64 {
            self.0
        }
    }

    #[test]
    fn the_stamp_ring_searches_answer_as_the_walks_do() {
        let mut rng = SplitMix64::new(11);
        let mut ring = StampRing::<At, 64>::new(At(0, 0));
        let mut plain = Ring::<At, 64>::new(At(0, 0));
        let mut t = 0i64;
        for k in 0..20_000u32 {
            // Mostly forward with repeats; now and then a jump back in time or an extreme stamp.
            t = match rng.next_u64() % 50 {
                0 => t.saturating_sub((rng.next_u64() % 100) as i64),
                1 => i64::MIN + (rng.next_u64() % 3) as i64,
                2 => i64::MAX - (rng.next_u64() % 3) as i64,
                3..=10 => t,
                _ => t.saturating_add((rng.next_u64() % 5) as i64),
            };
            ring.push_evicting(At(t, k));
            plain.push_evicting(At(t, k));
            let now = t.saturating_add((rng.next_u64() % 7) as i64 - 2);
            let span = (rng.next_u64() % 80) as i64;
            let older = |s: i64| now.saturating_sub(s) >= span;
            let recent = |s: i64| now.saturating_sub(s) < span;
            assert_eq!(ring.newest_where(older), plain.iter().rev().find(|v| older(v.0)), "{k}");
            let got: Vec<At> = ring.newest_while(recent).copied().collect();
            let want: Vec<At> = plain.iter().rev().take_while(|v| recent(v.0)).copied().collect();
            assert_eq!(ring.count_while(recent), want.len(), "{k}");
            assert_eq!(got, want, "{k}");
        }
    }
}
