//! The slot protocol: how the writer claims and publishes a slot and how readers pin it.
//!
//! Each slot has a control word `ctl` and a sequence word `seq` (`SlotHeader` in `src/layout.rs`):
//!
//! ```text
//!  ctl:  bit 63      WRITING: the writer owns the slot and is filling it
//!        bits 0..63  bit r set: reader table entry r holds a lease on the entry in this slot
//!  seq:  the sequence number (1-based) of the entry the slot holds; 0 while being written or empty
//! ```
//!
//! - The writer claims a slot only when `ctl == 0` (no lease, not writing) with one CAS to
//!   `WRITING`, so it never overwrites a leased entry and never waits: a leased slot is skipped.
//! - A reader pins with a CAS loop that sets its bit only while `WRITING` is clear, then re-checks
//!   `seq`. While its bit is set the writer's CAS from 0 cannot succeed, so the entry is stable.
//!   Pins never set a bit blindly (no `fetch_or`), so `ctl` never carries a bit that does not
//!   stand for a real lease, and the writer's publishing store of 0 cannot erase one.
//! - Because each reader owns exactly one bit, releasing the leases of a dead reader is an
//!   idempotent `fetch_and` per slot, with no window where a count could go wrong.
//!
//! The functions here touch only atomics, so the same code runs on shared memory and, under
//! `--cfg loom`, in the model checker (`tests/loom.rs`).

use crate::primitive::{AtomicU64, Ordering};

/// Bit 63 of a slot's `ctl` word: the writer owns the slot.
pub const WRITING: u64 = 1 << 63;

/// Reader-table entry `pid` word while a reclaimer releases a dead reader's leases.
pub const ENTRY_RECLAIMING: u64 = u64::MAX;

/// Registrar: takes a free reader-table entry (`pid` word 0) for process `me`.
///
/// The entry's other words (its name and resume record) are the registrar's from then on;
/// everything its previous owner or reclaimer stored before [`free_entry`] is visible.
pub fn claim_entry(pid: &AtomicU64, me: u64) -> bool {
    // Acquire pairs with the Release store in `free_entry`: the previous owner's record and
    // the release of its lease bits happen before our use of the entry.
    pid.compare_exchange(0, me, Ordering::Acquire, Ordering::Relaxed)
        .is_ok()
}

/// Reclaimer: takes the entry of the dead process `dead` exclusively, so that two reclaimers
/// never release the bits of a reader that registered at this index in between.
pub fn begin_reclaim(pid: &AtomicU64, dead: u64) -> bool {
    // AcqRel: Acquire pairs with the owner's Release stores (its record is visible); Release
    // is not needed but harmless.
    pid.compare_exchange(dead, ENTRY_RECLAIMING, Ordering::AcqRel, Ordering::Relaxed)
        .is_ok()
}

/// Owner (closing) or reclaimer: frees the entry. The entry's lease bits must be released
/// before; its name and resume record stay for a later [`claim_entry`].
pub fn free_entry(pid: &AtomicU64) {
    // Release pairs with the Acquire CAS in `claim_entry`.
    pid.store(0, Ordering::Release);
}

/// Outcome of [`pin`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pin {
    /// The reader's bit is set and the slot holds the wanted entry.
    Pinned,
    /// The writer is filling the slot: the wanted entry is gone (or not yet there).
    Writing,
    /// The slot holds another entry; the reader's bit was released again.
    Other,
}

/// Writer: claims a slot if no reader holds it and it is not being written.
///
/// On success the slot's `seq` is 0 and the caller may write the data area.
pub fn try_claim(ctl: &AtomicU64, seq: &AtomicU64) -> bool {
    // Acquire pairs with the Release `fetch_and` in `unpin` (and the reclaimer's): every read a
    // reader made of the old entry happens before the writes of the new one.
    if ctl
        .compare_exchange(0, WRITING, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return false;
    }
    // Relaxed: no reader can pin while WRITING is set; the value is ordered for later pinners
    // by the Release store in `publish`.
    seq.store(0, Ordering::Relaxed);
    true
}

/// Writer: makes a claimed slot hold entry `new_seq` and opens it for pinning.
pub fn publish(ctl: &AtomicU64, seq: &AtomicU64, new_seq: u64) {
    seq.store(new_seq, Ordering::Relaxed);
    // Release pairs with the Acquire CAS in `pin`: a reader that pins sees the data, the length,
    // the stamp and `seq` written while the slot was claimed.
    ctl.store(0, Ordering::Release);
}

/// Writer: gives back a claimed slot without publishing (its `seq` stays 0).
pub fn abandon(ctl: &AtomicU64) {
    // Release pairs with the Acquire CAS in `pin`, so a pinner sees `seq == 0`.
    ctl.store(0, Ordering::Release);
}

/// Reader: pins the slot for reader bit `bit` if it holds entry `want`.
pub fn pin(ctl: &AtomicU64, seq: &AtomicU64, bit: u64, want: u64) -> Pin {
    let mut c = ctl.load(Ordering::Relaxed);
    loop {
        if c & WRITING != 0 {
            return Pin::Writing;
        }
        // Acquire pairs with the Release store in `publish` (the RMWs of other readers continue
        // its release sequence): the entry's contents happen before our reads.
        match ctl.compare_exchange_weak(c, c | bit, Ordering::Acquire, Ordering::Relaxed) {
            Ok(_) => break,
            Err(now) => c = now,
        }
    }
    // Relaxed: ordered by the Acquire CAS above; the writer cannot change `seq` while our bit
    // is set.
    if seq.load(Ordering::Relaxed) == want {
        Pin::Pinned
    } else {
        unpin(ctl, bit);
        Pin::Other
    }
}

/// Reader (or the reclaimer of a dead reader): releases the lease of reader bit `bit`.
pub fn unpin(ctl: &AtomicU64, bit: u64) {
    // Release pairs with the Acquire CAS in `try_claim`: our reads of the entry happen before
    // the writer's next writes to the slot.
    ctl.fetch_and(!bit, Ordering::Release);
}

#[cfg(all(test, not(loom)))]
mod tests {
    //! An in-process stress test of the protocol with std threads (counts shrink under Miri,
    //! which also checks the data accesses for races); the exhaustive models are in
    //! `tests/loom.rs`.
    use super::*;
    use std::cell::UnsafeCell;
    use std::sync::Arc;

    struct Slot {
        ctl: AtomicU64,
        seq: AtomicU64,
        data: UnsafeCell<[u64; 4]>,
    }

    // SAFETY: access to `data` follows the slot protocol under test.
    unsafe impl Sync for Slot {}

    #[test]
    fn pinned_entries_are_never_torn() {
        let rounds: u64 = if cfg!(miri) { 50 } else { 20_000 };
        let slot = Arc::new(Slot {
            ctl: AtomicU64::new(0),
            seq: AtomicU64::new(0),
            data: UnsafeCell::new([0; 4]),
        });
        let readers: Vec<_> = (0..2u32)
            .map(|r| {
                let s = Arc::clone(&slot);
                std::thread::spawn(move || {
                    let mut seen = 0;
                    for _ in 0..rounds {
                        let want = s.seq.load(Ordering::Relaxed);
                        if want != 0 && pin(&s.ctl, &s.seq, 1 << r, want) == Pin::Pinned {
                            // SAFETY: pinned: the writer cannot claim the slot.
                            let d = unsafe { *s.data.get() };
                            assert_eq!(d, [want; 4], "torn entry");
                            unpin(&s.ctl, 1 << r);
                            seen += 1;
                        }
                    }
                    seen
                })
            })
            .collect();
        let mut written = 0;
        for n in 1..=rounds {
            if try_claim(&slot.ctl, &slot.seq) {
                // SAFETY: claimed: no reader can pin until `publish`.
                unsafe { *slot.data.get() = [n; 4] };
                publish(&slot.ctl, &slot.seq, n);
                written += 1;
            }
        }
        for r in readers {
            r.join().unwrap();
        }
        assert!(written > 0);
        assert_eq!(slot.ctl.load(Ordering::Relaxed), 0);
    }
}
