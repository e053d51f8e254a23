//! Work counters for long loops (WEVG, colouring, M3C2, map correction), which a
//! front end may draw as a progress bar. One counter for the process: a stage
//! `begin`s with its amount of work, its loops `add` what they finished, and it
//! `end`s. Counting never changes a result.

use std::sync::atomic::{AtomicU64, Ordering};

static DONE: AtomicU64 = AtomicU64::new(0);
static TOTAL: AtomicU64 = AtomicU64::new(0);

/// Work is counted in batches of this many items (one atomic add a batch).
pub const BATCH: usize = 4096;

/// A stage of `total` items starts.
pub fn begin(total: usize) {
    DONE.store(0, Ordering::Relaxed);
    TOTAL.store(total as u64, Ordering::Relaxed);
}

/// `n` more items are done.
pub fn add(n: usize) {
    DONE.fetch_add(n as u64, Ordering::Relaxed);
}

/// Counts item `i` of a loop: one add every [`BATCH`] items.
pub fn tick(i: usize) {
    if i % BATCH == BATCH - 1 {
        add(BATCH);
    }
}

/// The stage is over.
pub fn end() {
    TOTAL.store(0, Ordering::Relaxed);
}

/// `(done, total)` of the running stage, if one is counting.
pub fn get() -> Option<(u64, u64)> {
    let total = TOTAL.load(Ordering::Relaxed);
    (total > 0).then(|| (DONE.load(Ordering::Relaxed).min(total), total))
}
