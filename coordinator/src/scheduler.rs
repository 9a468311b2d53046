//! The tile table of one job: pending → leased → done, with bounded
//! retries. Pure state (time is passed in), so every transition is tested
//! without a network or a clock.

use std::time::{Duration, Instant};

/// Where one tile is: pending, leased, done or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum TileState {
    /// Waiting; not leased before `not_before` (retry backoff).
    Pending {
        /// The earliest time the tile may be leased.
        not_before: Instant,
    },
    /// Leased to a worker until `deadline`.
    Leased {
        /// The lease's id, named by the worker's heartbeats and reports.
        lease_id: String,
        /// The worker holding the lease.
        worker_id: String,
        /// When the lease expires unless a heartbeat extends it.
        deadline: Instant,
        /// When the lease began: heartbeats extend a lease only up to a
        /// maximum lifetime, so a hung worker cannot hold a tile forever.
        since: Instant,
    },
    /// The tile's output is committed.
    Done,
    /// Attempts exhausted or a non-retryable failure.
    Failed,
}

/// One tile's entry in the table.
#[derive(Debug, Clone)]
pub struct TileSlot {
    /// Where the tile is.
    pub state: TileState,
    /// Attempts started (the current one included).
    pub attempts: u32,
    /// Failed attempts that were not counted (storage outages).
    pub uncounted: u32,
    /// Why the last attempt failed (or why the tile's output was reopened).
    pub last_error: Option<String>,
}

/// What became of a failed or expired attempt.
#[derive(Debug, Clone, PartialEq)]
pub enum AttemptOutcome {
    /// Back to pending, leasable after the backoff.
    Retry {
        /// The backoff before the tile may be leased again.
        after: Duration,
    },
    /// The tile has failed for good.
    Exhausted,
    /// The lease was not (or no longer) current: nothing changed.
    Stale,
}

/// How many tiles are in each state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TileCounts {
    /// Tiles waiting to be leased (backoffs included).
    pub pending: usize,
    /// Tiles under a lease.
    pub leased: usize,
    /// Tiles whose output is committed.
    pub done: usize,
    /// Tiles that have failed for good.
    pub failed: usize,
}

/// The tiles of one job, with its retry policy.
#[derive(Debug)]
pub struct TileTable {
    /// One slot per tile, in the manifest's tile order.
    pub tiles: Vec<TileSlot>,
    /// Counted attempts per tile before it fails (at least 1).
    pub max_attempts: u32,
    /// Delay before the first retry; it doubles with each further failure.
    pub backoff: Duration,
    /// The longest retry delay.
    pub max_backoff: Duration,
    /// Attempts beyond each tile's first (expired, failed or lost leases).
    pub retries: u32,
}

impl TileTable {
    /// A table of `n` pending tiles, all leasable from `now`.
    pub fn new(n: usize, max_attempts: u32, backoff: Duration, max_backoff: Duration, now: Instant) -> Self {
        Self {
            tiles: (0..n)
                .map(|_| TileSlot {
                    state: TileState::Pending { not_before: now },
                    attempts: 0,
                    uncounted: 0,
                    last_error: None,
                })
                .collect(),
            max_attempts: max_attempts.max(1),
            backoff,
            max_backoff,
            retries: 0,
        }
    }

    /// Marks a tile done without a lease (its output was committed by an
    /// earlier run).
    pub fn mark_done(&mut self, idx: usize) {
        self.tiles[idx].state = TileState::Done;
    }

    /// Leases the first leasable tile to `worker_id`; returns the tile
    /// index and the attempt number.
    pub fn lease(&mut self, now: Instant, worker_id: &str, lease_id: &str, timeout: Duration) -> Option<(usize, u32)> {
        let idx = self
            .tiles
            .iter()
            .position(|t| matches!(t.state, TileState::Pending { not_before } if not_before <= now))?;
        let slot = &mut self.tiles[idx];
        slot.attempts += 1;
        if slot.attempts > 1 {
            self.retries += 1;
        }
        slot.state = TileState::Leased {
            lease_id: lease_id.into(),
            worker_id: worker_id.into(),
            deadline: now + timeout,
            since: now,
        };
        Some((idx, slot.attempts))
    }

    fn is_current(&self, idx: usize, lease_id: &str) -> bool {
        matches!(&self.tiles[idx].state, TileState::Leased { lease_id: l, .. } if l == lease_id)
    }

    /// Extends a current lease's deadline (heartbeat), but never beyond
    /// `max_lifetime` after the lease began.
    pub fn extend(&mut self, idx: usize, lease_id: &str, deadline: Instant, max_lifetime: Duration) -> bool {
        match &mut self.tiles[idx].state {
            TileState::Leased {
                lease_id: l,
                deadline: d,
                since,
                ..
            } if l == lease_id => {
                *d = deadline.min(*since + max_lifetime);
                true
            }
            _ => false,
        }
    }

    /// A committed tile: done whatever its lease state (its output is
    /// durable, so a late report from an expired lease still counts).
    pub fn complete(&mut self, idx: usize) -> bool {
        let was_done = self.tiles[idx].state == TileState::Done;
        self.tiles[idx].state = TileState::Done;
        !was_done
    }

    /// A failed attempt (reported, expired, or its worker lost).
    pub fn fail(
        &mut self,
        idx: usize,
        lease_id: &str,
        retryable: bool,
        message: String,
        now: Instant,
    ) -> AttemptOutcome {
        if !self.is_current(idx, lease_id) {
            return AttemptOutcome::Stale;
        }
        let slot = &mut self.tiles[idx];
        slot.last_error = Some(message);
        if !retryable || slot.attempts >= self.max_attempts {
            slot.state = TileState::Failed;
            return AttemptOutcome::Exhausted;
        }
        let after = self
            .backoff
            .saturating_mul(1 << (slot.attempts - 1).min(16))
            .min(self.max_backoff);
        slot.state = TileState::Pending {
            not_before: now + after,
        };
        AttemptOutcome::Retry { after }
    }

    /// A failed attempt that does not count against the tile's attempts
    /// (the object store was unreachable): back to pending after a backoff
    /// that grows with the tile's run of such failures.
    pub fn fail_uncounted(&mut self, idx: usize, lease_id: &str, message: String, now: Instant) -> AttemptOutcome {
        if !self.is_current(idx, lease_id) {
            return AttemptOutcome::Stale;
        }
        let slot = &mut self.tiles[idx];
        slot.last_error = Some(message);
        slot.attempts -= 1;
        slot.uncounted += 1;
        let after = self
            .backoff
            .saturating_mul(1 << slot.uncounted.min(16))
            .min(self.max_backoff);
        slot.state = TileState::Pending {
            not_before: now + after,
        };
        AttemptOutcome::Retry { after }
    }

    /// A done tile whose committed output was lost: pending again, with a
    /// fresh attempt budget.
    pub fn reopen(&mut self, idx: usize, now: Instant, message: String) {
        let slot = &mut self.tiles[idx];
        slot.state = TileState::Pending { not_before: now };
        slot.attempts = 0;
        slot.last_error = Some(message);
    }

    /// Hands a lease back without counting the attempt (graceful shutdown).
    pub fn release(&mut self, idx: usize, lease_id: &str, now: Instant) -> bool {
        if !self.is_current(idx, lease_id) {
            return false;
        }
        let slot = &mut self.tiles[idx];
        slot.attempts -= 1;
        slot.state = TileState::Pending { not_before: now };
        true
    }

    /// Current leases past their deadline: `(tile, lease id)`.
    pub fn expired(&self, now: Instant) -> Vec<(usize, String)> {
        self.tiles
            .iter()
            .enumerate()
            .filter_map(|(i, t)| match &t.state {
                TileState::Leased { lease_id, deadline, .. } if *deadline <= now => Some((i, lease_id.clone())),
                _ => None,
            })
            .collect()
    }

    /// Current leases of one worker: `(tile, lease id)`.
    pub fn leases_of(&self, worker_id: &str) -> Vec<(usize, String)> {
        self.tiles
            .iter()
            .enumerate()
            .filter_map(|(i, t)| match &t.state {
                TileState::Leased {
                    lease_id, worker_id: w, ..
                } if w == worker_id => Some((i, lease_id.clone())),
                _ => None,
            })
            .collect()
    }

    /// How many tiles are in each state.
    pub fn counts(&self) -> TileCounts {
        let mut c = TileCounts::default();
        for t in &self.tiles {
            match t.state {
                TileState::Pending { .. } => c.pending += 1,
                TileState::Leased { .. } => c.leased += 1,
                TileState::Done => c.done += 1,
                TileState::Failed => c.failed += 1,
            }
        }
        c
    }

    /// Whether every tile is done.
    pub fn all_done(&self) -> bool {
        self.tiles.iter().all(|t| t.state == TileState::Done)
    }

    /// The index of the first tile that has failed for good, if any.
    pub fn first_failed(&self) -> Option<usize> {
        self.tiles.iter().position(|t| t.state == TileState::Failed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Duration = Duration::from_secs(10);

    fn table(n: usize, attempts: u32) -> (TileTable, Instant) {
        let now = Instant::now();
        (
            TileTable::new(n, attempts, Duration::from_millis(100), Duration::from_secs(1), now),
            now,
        )
    }

    #[test]
    fn lease_complete_and_counts() {
        let (mut t, now) = table(2, 3);
        assert_eq!(t.lease(now, "w1", "L1", T), Some((0, 1)));
        assert_eq!(t.lease(now, "w2", "L2", T), Some((1, 1)));
        assert_eq!(t.lease(now, "w2", "L3", T), None);
        assert!(t.complete(0));
        assert!(!t.complete(0));
        let c = t.counts();
        assert_eq!((c.pending, c.leased, c.done, c.failed), (0, 1, 1, 0));
        t.complete(1);
        assert!(t.all_done());
    }

    #[test]
    fn failures_back_off_then_exhaust() {
        let (mut t, now) = table(1, 3);
        t.lease(now, "w", "L1", T);
        assert_eq!(
            t.fail(0, "L1", true, "boom".into(), now),
            AttemptOutcome::Retry {
                after: Duration::from_millis(100)
            }
        );
        // Not leasable during the backoff.
        assert_eq!(t.lease(now, "w", "L2", T), None);
        let later = now + Duration::from_millis(100);
        assert_eq!(t.lease(later, "w", "L2", T), Some((0, 2)));
        assert_eq!(
            t.fail(0, "L2", true, "boom".into(), later),
            AttemptOutcome::Retry {
                after: Duration::from_millis(200)
            }
        );
        let later = later + Duration::from_millis(200);
        assert_eq!(t.lease(later, "w", "L3", T), Some((0, 3)));
        assert_eq!(t.fail(0, "L3", true, "last".into(), later), AttemptOutcome::Exhausted);
        assert_eq!(t.first_failed(), Some(0));
        assert_eq!(t.tiles[0].last_error.as_deref(), Some("last"));
        assert_eq!(t.retries, 2);
        // A stale lease cannot change anything.
        assert_eq!(t.fail(0, "L1", true, "x".into(), later), AttemptOutcome::Stale);
    }

    #[test]
    fn non_retryable_fails_at_once_and_release_is_free() {
        let (mut t, now) = table(2, 5);
        t.lease(now, "w", "L1", T);
        assert_eq!(
            t.fail(0, "L1", false, "bad plan".into(), now),
            AttemptOutcome::Exhausted
        );
        assert_eq!(t.lease(now, "w", "L2", T), Some((1, 1)));
        assert!(t.release(1, "L2", now));
        assert_eq!(t.tiles[1].attempts, 0);
        assert_eq!(t.lease(now, "w", "L3", T), Some((1, 1)));
    }

    #[test]
    fn storage_failures_do_not_use_up_attempts_and_lost_outputs_reopen() {
        let (mut t, now) = table(1, 1);
        for i in 0..5 {
            let lease = format!("L{i}");
            assert_eq!(t.lease(now + 10 * T, "w", &lease, T), Some((0, 1)));
            assert!(matches!(
                t.fail_uncounted(0, &lease, "store down".into(), now),
                AttemptOutcome::Retry { .. }
            ));
        }
        assert_eq!(t.tiles[0].uncounted, 5);
        t.lease(now + 10 * T, "w", "L9", T);
        t.complete(0);
        t.reopen(0, now, "lost".into());
        assert_eq!(t.lease(now, "w", "L10", T), Some((0, 1)));
    }

    #[test]
    fn expiry_and_worker_loss() {
        let (mut t, now) = table(3, 3);
        t.lease(now, "a", "L1", T);
        t.lease(now, "b", "L2", T);
        t.lease(now, "a", "L3", T);
        assert!(t.extend(1, "L2", now + 2 * T, 10 * T));
        assert!(!t.extend(1, "L1", now + 2 * T, 10 * T));
        // Extensions stop at the maximum lifetime.
        assert!(t.extend(1, "L2", now + 100 * T, 3 * T));
        assert_eq!(t.expired(now + 3 * T).len(), 3);
        let exp = t.expired(now + T);
        assert_eq!(exp, vec![(0, "L1".to_string()), (2, "L3".to_string())]);
        assert_eq!(t.leases_of("a").len(), 2);
        assert_eq!(t.leases_of("b"), vec![(1, "L2".to_string())]);
    }
}
