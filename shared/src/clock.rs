//! Clocks handed to whatever paces or stamps: the process never reads a global clock directly,
//! so a replay can run on a test clock and be reproduced bit for bit (copper-rs' `RobotClock`).

/// A monotonic nanosecond clock that can also wait.
pub trait Clock {
    /// Now, nanoseconds.
    fn now_ns(&self) -> i64;
    /// Returns at or after `deadline_ns` (immediately when it has passed).
    fn sleep_until_ns(&self, deadline_ns: i64);
}

/// This host's `CLOCK_MONOTONIC`: the same clock in every process, so that a publish time taken
/// by one process can be compared with a receive time taken by another.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

/// `CLOCK_MONOTONIC` now, nanoseconds.
pub fn monotonic_now_ns() -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always available on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    // Saturating: a clock value never overflows into a wrapped (or, in debug, panicking) sum.
    ts.tv_sec.saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec)
}

/// `later_ns − earlier_ns`, saturated to the `i64` range: how this crate and the publisher
/// subtract clock values and stamps. Two values within `±2^62` (the input bound, `wire::MAX_STAMP_NS`) can still
/// be `2^63` apart, one more than `i64` holds; a plain `-` would panic in debug builds and wrap
/// in release ones.
pub fn elapsed_ns(later_ns: i64, earlier_ns: i64) -> i64 {
    later_ns.saturating_sub(earlier_ns)
}

/// Below this much time left, waiting spins instead of sleeping (the scheduler's wake-up
/// latency is larger than this).
const SPIN_BELOW_NS: i64 = 200_000;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> i64 {
        monotonic_now_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: i64) {
        loop {
            let left = elapsed_ns(deadline_ns, monotonic_now_ns());
            if left <= 0 {
                return;
            }
            if left > SPIN_BELOW_NS {
                std::thread::sleep(std::time::Duration::from_nanos((left - SPIN_BELOW_NS) as u64));
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// A clock that only moves when told to: sleeping jumps it to the deadline.
#[derive(Debug, Default)]
pub struct ManualClock {
    now: std::cell::Cell<i64>,
}

impl ManualClock {
    /// A clock at `start_ns`.
    pub fn new(start_ns: i64) -> Self {
        Self { now: std::cell::Cell::new(start_ns) }
    }

    /// Moves the clock forward by `ns` (saturating at the ends of `i64`).
    pub fn advance(&self, ns: i64) {
        self.now.set(self.now.get().saturating_add(ns));
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> i64 {
        self.now.get()
    }

    fn sleep_until_ns(&self, deadline_ns: i64) {
        if deadline_ns > self.now.get() {
            self.now.set(deadline_ns);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_never_goes_back_and_sleeps_until_the_deadline() {
        let c = MonotonicClock;
        let a = c.now_ns();
        c.sleep_until_ns(a + 2_000_000);
        let b = c.now_ns();
        assert!(b >= a + 2_000_000, "{a} {b}");
    }

    #[test]
    fn the_manual_clock_jumps_to_deadlines_and_never_back() {
        let c = ManualClock::new(10);
        c.sleep_until_ns(50);
        assert_eq!(c.now_ns(), 50);
        c.sleep_until_ns(20);
        assert_eq!(c.now_ns(), 50);
        c.advance(5);
        assert_eq!(c.now_ns(), 55);
        c.advance(i64::MAX);
        assert_eq!(c.now_ns(), i64::MAX, "advancing saturates");
    }

    #[test]
    fn clock_differences_saturate_instead_of_overflowing() {
        assert_eq!(elapsed_ns(5, 3), 2);
        assert_eq!(elapsed_ns(3, 5), -2);
        assert_eq!(elapsed_ns(1 << 62, -(1 << 62)), i64::MAX);
        // −2^63 is i64::MIN itself: exact, no saturation needed that way round.
        assert_eq!(elapsed_ns(-(1 << 62), 1 << 62), i64::MIN);
        assert_eq!(elapsed_ns(i64::MIN, i64::MAX), i64::MIN);
        assert_eq!(elapsed_ns(i64::MAX, i64::MIN), i64::MAX);
    }

    #[test]
    fn deadlines_at_the_ends_of_i64_do_not_overflow() {
        // Long past: returns at once (`i64::MIN − now` would overflow).
        MonotonicClock.sleep_until_ns(i64::MIN);
        MonotonicClock.sleep_until_ns(-(1 << 62));
        let c = ManualClock::new(i64::MIN);
        c.sleep_until_ns(i64::MAX);
        assert_eq!(c.now_ns(), i64::MAX);
    }
}
