//! The robot's monotonic clock seen from the station, by round trips (NTP's minimum-delay filter):
//! the station sends its time `t0`, the robot's export replies with its own `t1`, the reply
//! arrives at `t3`. With the link's delay the same both ways, `t1 - (t0 + t3) / 2` is the robot
//! clock minus the station clock, wrong by at most half the round trip; of the last [`WINDOW`]
//! round trips the shortest gives the estimate. `publish_ns` never crosses hosts as a time: each
//! side's latencies stay on its own clock, and the link's is this estimate's (`timing.link`).

use std::sync::Mutex;

/// Round trips kept; the shortest of them gives the offset.
pub(crate) const WINDOW: usize = 32;

/// Payload of a clock query (`t0`) and of its reply (`t0`, `t1`), little-endian i64s.
pub(crate) const QUERY_LEN: usize = 8;
/// See [`QUERY_LEN`].
pub(crate) const REPLY_LEN: usize = 16;

/// One round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct RoundTrip {
    rtt_ns: i64,
    offset_ns: i64,
}

/// The current estimate: robot clock minus station clock, and the round trip it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Offset {
    /// Robot `CLOCK_MONOTONIC` minus station `CLOCK_MONOTONIC`, ns.
    pub(crate) offset_ns: i64,
    /// The round trip of the estimate, ns: the offset is within half of it.
    pub(crate) rtt_ns: i64,
}

/// The round trips of one robot, shared between Zenoh's reply callbacks and the import loop.
#[derive(Debug, Default)]
pub(crate) struct ClockEstimate {
    inner: Mutex<Window>,
}

#[derive(Debug, Default)]
struct Window {
    trips: heapless::Deque<RoundTrip, WINDOW>,
    replies: u64,
    refused: u64,
}

impl ClockEstimate {
    /// Takes a reply received at `t3_ns` (station clock). A malformed reply, or one whose times
    /// cannot be a round trip (t3 before t0, beyond a minute), is counted and ignored.
    pub(crate) fn on_reply(&self, payload: &[u8], t3_ns: i64) {
        let mut w = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let Some(trip) = parse_reply(payload, t3_ns) else {
            w.refused += 1;
            return;
        };
        w.replies += 1;
        if w.trips.is_full() {
            w.trips.pop_front();
        }
        let _ = w.trips.push_back(trip);
    }

    /// The shortest round trip's offset, once a reply came.
    pub(crate) fn offset(&self) -> Option<Offset> {
        let w = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        w.trips.iter().min_by_key(|t| t.rtt_ns).map(|t| Offset { offset_ns: t.offset_ns, rtt_ns: t.rtt_ns })
    }

    /// Replies taken and refused.
    pub(crate) fn counts(&self) -> (u64, u64) {
        let w = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        (w.replies, w.refused)
    }
}

/// The reply payload of the robot's clock queryable for a query carrying `t0`.
pub(crate) fn reply(query: &[u8], t1_ns: i64) -> Option<[u8; REPLY_LEN]> {
    let t0: [u8; QUERY_LEN] = query.try_into().ok()?;
    let mut out = [0u8; REPLY_LEN];
    out[..8].copy_from_slice(&t0);
    out[8..].copy_from_slice(&t1_ns.to_le_bytes());
    Some(out)
}

fn parse_reply(payload: &[u8], t3_ns: i64) -> Option<RoundTrip> {
    let bytes: [u8; REPLY_LEN] = payload.try_into().ok()?;
    let t0 = i64::from_le_bytes(bytes[..8].try_into().ok()?);
    let t1 = i64::from_le_bytes(bytes[8..].try_into().ok()?);
    let rtt_ns = t3_ns.checked_sub(t0)?;
    if !(0..=60_000_000_000).contains(&rtt_ns) {
        return None;
    }
    // t1 - (t0 + t3) / 2 without overflow: t0 + rtt / 2 is the midpoint.
    let offset_ns = t1.checked_sub(t0.checked_add(rtt_ns / 2)?)?;
    Some(RoundTrip { rtt_ns, offset_ns })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trip(estimate: &ClockEstimate, t0: i64, t1: i64, t3: i64) {
        let r = reply(&t0.to_le_bytes(), t1).expect("reply");
        estimate.on_reply(&r, t3);
    }

    #[test]
    fn the_shortest_round_trip_gives_the_offset() {
        let e = ClockEstimate::default();
        assert_eq!(e.offset(), None);
        // Robot clock = station + 1 000 000; a symmetric 10 us trip and a lopsided 300 us one.
        trip(&e, 5_000, 5_000 + 1_000_000 + 5_000, 15_000);
        trip(&e, 100_000, 100_000 + 1_000_000 + 250_000, 400_000);
        assert_eq!(e.offset(), Some(Offset { offset_ns: 1_000_000, rtt_ns: 10_000 }));
        assert_eq!(e.counts(), (2, 0));
    }

    #[test]
    fn impossible_replies_are_counted_not_used() {
        let e = ClockEstimate::default();
        e.on_reply(&[0u8; 3], 10);
        trip(&e, 100, 0, 50); // arrived before it left
        trip(&e, i64::MIN, i64::MAX, i64::MAX); // overflow
        assert_eq!(e.offset(), None);
        assert_eq!(e.counts(), (0, 3));
    }

    #[test]
    fn the_window_forgets_old_trips() {
        let e = ClockEstimate::default();
        trip(&e, 0, 100, 2); // the best, then pushed out
        for k in 0..WINDOW as i64 {
            trip(&e, 1_000 * k, 1_000 * k + 500 + 50, 1_000 * k + 100);
        }
        assert_eq!(e.offset(), Some(Offset { offset_ns: 500, rtt_ns: 100 }));
    }
}
