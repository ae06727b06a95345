//! RPE pair selection (METRICS.md section 4; evo 1.38's `filters.id_pairs_from_delta`), one pose
//! at a time, over a storage parameter: every pose for the batch ([`Vec`]), a bounded ring for
//! a stream. Both drivers feed the matched-pair sequence through [`PairSelector`] and get the
//! same pairs in the same order. Batch-only: all-pairs angle deltas, which compare every pose
//! with every later one ([`crate::relative`]).

use crate::options::{DELTA_REL_TOL, Delta, PairOptions};
use crate::ring::Ring;
use posegauge_shared::Pose;

/// A pose of the pair source as the selector keeps it, with what the driver attached.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairNode<P> {
    /// Index in the segment's matched-pair sequence.
    pub(crate) seq: u64,
    pub(crate) stamp_ns: i64,
    /// Path length of the pair source from the segment's first pose (metres all-pairs).
    pub(crate) acc_m: f64,
    pub(crate) item: P,
}

/// Where the selector keeps the poses a later pair may start from.
pub(crate) trait PairStore<P: Copy> {
    /// Appends; returns the node pushed out when the store is full.
    fn keep(&mut self, node: PairNode<P>) -> Option<PairNode<P>>;
    /// The node of sequence number `seq`, if still held.
    fn node(&self, seq: u64) -> Option<PairNode<P>>;
    fn forget(&mut self);
}

impl<P: Copy> PairStore<P> for Vec<PairNode<P>> {
    fn keep(&mut self, node: PairNode<P>) -> Option<PairNode<P>> {
        self.push(node);
        None
    }
    fn node(&self, seq: u64) -> Option<PairNode<P>> {
        let index = usize::try_from(seq.checked_sub(self.first()?.seq)?).ok()?;
        self.get(index).copied()
    }
    fn forget(&mut self) {
        self.clear();
    }
}

impl<P: Copy, const N: usize> PairStore<P> for Ring<PairNode<P>, N> {
    fn keep(&mut self, node: PairNode<P>) -> Option<PairNode<P>> {
        self.push_evicting(node)
    }
    fn node(&self, seq: u64) -> Option<PairNode<P>> {
        let index = usize::try_from(seq.checked_sub(self.front()?.seq)?).ok()?;
        self.get(index).copied()
    }
    fn forget(&mut self) {
        self.clear();
    }
}

/// The pair rule, resolved from the options.
#[derive(Debug, Clone, Copy)]
pub(crate) enum PairRule {
    FramesConsecutive(u64),
    FramesAll(u64),
    SecondsConsecutive { delta_ns: i64, max_ns: i64 },
    SecondsAll { delta_ns: i64, max_ns: i64 },
    MetersConsecutive(f64),
    MetersAll { delta: f64, tol: f64 },
    AngleConsecutive(f64),
}

impl PairRule {
    /// The rule of `opts`; `None` for all-pairs angles (batch only).
    pub(crate) fn of(opts: &PairOptions) -> Option<Self> {
        let (delta_ns, max_ns) = opts.delta.seconds_window_ns().unwrap_or_default();
        Some(match (opts.delta, opts.all_pairs) {
            (Delta::Frames(d), false) => PairRule::FramesConsecutive(d.into()),
            (Delta::Frames(d), true) => PairRule::FramesAll(d.into()),
            (Delta::Seconds { .. }, false) => PairRule::SecondsConsecutive { delta_ns, max_ns },
            (Delta::Seconds { .. }, true) => PairRule::SecondsAll { delta_ns, max_ns },
            (Delta::Meters(m), false) => PairRule::MetersConsecutive(m),
            (Delta::Meters(m), true) => PairRule::MetersAll { delta: m, tol: m * DELTA_REL_TOL },
            (Delta::Radians(rad) | Delta::Degrees { rad, .. }, false) => PairRule::AngleConsecutive(rad),
            (Delta::Radians(_) | Delta::Degrees { .. }, true) => return None,
        })
    }
}

/// Chooses RPE pairs `(a, b)` one pose at a time; `S` keeps the poses a pair may still start from.
pub(crate) struct PairSelector<P: Copy, S: PairStore<P>> {
    pub(crate) rule: PairRule,
    store: S,
    seq: u64,
    anchor: Option<PairNode<P>>,
    prev_source: Option<Pose>,
    /// Path (metres) or angle (rad) since the anchor; total path for metres all-pairs.
    accum: f64,
    /// Oldest undecided start (all-pairs seconds and metres).
    cursor: u64,
    /// First pose of the current run of equal path lengths (metres all-pairs).
    run_start: u64,
    last_acc: f64,
    /// Starts that could not form their pair because the store had forgotten them.
    pub(crate) starts_lost: u64,
    /// Whether the delta reached past what the store holds.
    pub(crate) exceeds_store: bool,
}

impl<P: Copy, S: PairStore<P>> PairSelector<P, S> {
    pub(crate) fn new(rule: PairRule, store: S) -> Self {
        Self {
            rule,
            store,
            seq: 0,
            anchor: None,
            prev_source: None,
            accum: 0.0,
            cursor: 0,
            run_start: 0,
            last_acc: 0.0,
            starts_lost: 0,
            exceeds_store: false,
        }
    }

    /// Keeps a node; a start still undecided that falls out is counted.
    fn keep(&mut self, node: PairNode<P>) {
        if let Some(old) = self.store.keep(node)
            && old.seq >= self.cursor
            && matches!(self.rule, PairRule::SecondsAll { .. } | PairRule::MetersAll { .. })
        {
            self.starts_lost += 1;
            self.exceeds_store = true;
            self.cursor = old.seq + 1;
        }
    }

    /// The next pose of the pair source (`source`, at `stamp_ns`), with the driver's `item`;
    /// every pair it completes goes to `emit(start, end)`.
    pub(crate) fn push(&mut self, stamp_ns: i64, source: &Pose, item: P, emit: &mut impl FnMut(&P, &P)) {
        let k = self.seq;
        self.seq += 1;
        let mut node = PairNode { seq: k, stamp_ns, acc_m: 0.0, item };
        let src = *source;
        match self.rule {
            PairRule::FramesConsecutive(d) => match self.anchor {
                None => self.anchor = Some(node),
                Some(a) if k - a.seq == d => {
                    emit(&a.item, &node.item);
                    self.anchor = Some(node);
                }
                Some(_) => {}
            },
            PairRule::FramesAll(d) => {
                if k >= d {
                    match self.store.node(k - d) {
                        Some(a) => emit(&a.item, &node.item),
                        None => self.starts_lost += 1,
                    }
                }
                self.keep(node);
            }
            PairRule::SecondsConsecutive { delta_ns, max_ns } => match self.anchor {
                None => self.anchor = Some(node),
                Some(a) if stamp_ns >= a.stamp_ns.saturating_add(delta_ns) => {
                    if stamp_ns.saturating_sub(a.stamp_ns) <= max_ns {
                        emit(&a.item, &node.item);
                    }
                    self.anchor = Some(node);
                }
                Some(_) => {}
            },
            PairRule::SecondsAll { delta_ns, max_ns } => {
                while self.cursor < k {
                    let Some(a) = self.store.node(self.cursor) else { break };
                    if stamp_ns < a.stamp_ns.saturating_add(delta_ns) {
                        break;
                    }
                    if stamp_ns.saturating_sub(a.stamp_ns) <= max_ns {
                        emit(&a.item, &node.item);
                    }
                    self.cursor += 1;
                }
                self.keep(node);
            }
            PairRule::MetersConsecutive(delta) | PairRule::AngleConsecutive(delta) => {
                match self.prev_source {
                    None => {
                        self.anchor = Some(node);
                        self.accum = 0.0;
                    }
                    Some(prev) => {
                        self.accum += match self.rule {
                            PairRule::AngleConsecutive(_) => prev.between(&src).rotation_angle_rad(),
                            _ => (src.translation - prev.translation).norm(),
                        };
                        if self.accum >= delta
                            && let Some(a) = self.anchor
                        {
                            emit(&a.item, &node.item);
                            self.accum = 0.0;
                            self.anchor = Some(node);
                        }
                    }
                }
                self.prev_source = Some(src);
            }
            PairRule::MetersAll { delta, tol } => {
                if let Some(prev) = self.prev_source {
                    // evo's cumulative sum: `total += ‖p_{k−1} − p_k‖`.
                    self.accum += (prev.translation - src.translation).norm();
                }
                node.acc_m = self.accum;
                while self.cursor < k {
                    let Some(a) = self.store.node(self.cursor) else { break };
                    if (node.acc_m - a.acc_m) < delta {
                        break;
                    }
                    // `node` is the first pose at least `delta` on; its predecessor's value first
                    // appears at the start of its run (but after the start pose).
                    let before = (k > self.cursor + 1).then(|| self.run_start.max(self.cursor + 1));
                    self.resolve_meters(&a, before, Some(&node), delta, tol, emit);
                    self.cursor += 1;
                }
                if k == 0 || node.acc_m != self.last_acc {
                    self.run_start = k;
                }
                self.last_acc = node.acc_m;
                self.prev_source = Some(src);
                self.keep(node);
            }
        }
    }

    /// evo's choice for a metres all-pairs start `a`: of the `j > i` minimizing
    /// `|(dⱼ − dᵢ) − delta|` (first minimum), the candidate before `hi` (the first pose of its run
    /// of equal path lengths) or `hi` when strictly nearer, kept within the tolerance.
    fn resolve_meters(
        &self,
        a: &PairNode<P>,
        before: Option<u64>,
        hi: Option<&PairNode<P>>,
        delta: f64,
        tol: f64,
        emit: &mut impl FnMut(&P, &P),
    ) {
        let resid = |x: &PairNode<P>| ((x.acc_m - a.acc_m) - delta).abs();
        let mut best = before.and_then(|s| self.store.node(s));
        if let Some(h) = hi
            && best.as_ref().is_none_or(|b| resid(h) < resid(b))
        {
            best = Some(*h);
        }
        if let Some(b) = best
            && resid(&b) <= tol
        {
            emit(&a.item, &b.item);
        }
    }

    /// Ends the sequence: decides pending metres starts and forgets every anchor.
    pub(crate) fn end_segment(&mut self, emit: &mut impl FnMut(&P, &P)) {
        if let PairRule::MetersAll { delta, tol } = self.rule {
            while self.cursor + 1 < self.seq {
                let i = self.cursor;
                if let Some(a) = self.store.node(i) {
                    self.resolve_meters(&a, Some(self.run_start.max(i + 1)), None, delta, tol, emit);
                }
                self.cursor += 1;
            }
        }
        self.store.forget();
        (self.seq, self.anchor, self.prev_source) = (0, None, None);
        (self.accum, self.cursor, self.run_start, self.last_acc) = (0.0, 0, 0, 0.0);
    }
}
