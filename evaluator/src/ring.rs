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
