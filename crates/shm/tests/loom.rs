//! Loom models of the slot protocol and the reader-table entry protocol
//! ([`syncscan_shm::protocol`]: claiming, reclaiming and freeing an entry whose resume record
//! a named fifo reader takes over).
//!
//! Run with bounded preemptions:
//! `RUSTFLAGS="--cfg loom" LOOM_MAX_PREEMPTIONS=3 cargo test -p syncscan-shm --test loom --release`
//!
//! The slot's data is a `loom::cell::UnsafeCell`, so loom reports any read of the data that
//! races with the writer's write; the assertions check that a pinned entry is never torn.
#![cfg(loom)]

use loom::cell::UnsafeCell;
use loom::sync::atomic::AtomicU64;
use loom::sync::Arc;
use loom::thread;
use syncscan_shm::protocol::{self, Pin};

struct Slot {
    ctl: AtomicU64,
    seq: AtomicU64,
    /// Two words, written separately, so that a torn read would be visible.
    data: UnsafeCell<[u64; 2]>,
}

// SAFETY: loom checks every access of `data`; this impl only lets the model share the slot.
unsafe impl Sync for Slot {}

fn write(slot: &Slot, n: u64) -> bool {
    if !protocol::try_claim(&slot.ctl, &slot.seq) {
        return false;
    }
    // SAFETY: the slot is claimed (WRITING); loom checks that no reader accesses it now.
    slot.data.with_mut(|p| unsafe {
        (*p)[0] = n;
        (*p)[1] = n;
    });
    protocol::publish(&slot.ctl, &slot.seq, n);
    true
}

fn read(slot: &Slot, bit: u64, want: u64) -> bool {
    if protocol::pin(&slot.ctl, &slot.seq, bit, want) != Pin::Pinned {
        return false;
    }
    // SAFETY: our bit is set, so the writer cannot claim the slot; loom checks it.
    let d = slot.data.with(|p| unsafe { *p });
    assert_eq!(d, [want, want], "a pinned entry is never torn");
    protocol::unpin(&slot.ctl, bit);
    true
}

#[test]
fn writer_never_overwrites_a_pinned_entry() {
    loom::model(|| {
        let slot = Arc::new(Slot {
            ctl: AtomicU64::new(0),
            seq: AtomicU64::new(0),
            data: UnsafeCell::new([0, 0]),
        });
        assert!(write(&slot, 1));
        let s = Arc::clone(&slot);
        let writer = thread::spawn(move || {
            write(&s, 2);
        });
        let s = Arc::clone(&slot);
        let reader = thread::spawn(move || {
            // Either entry 1 (if pinned before the rewrite) or entry 2 (after), never a mix.
            if !read(&s, 1 << 0, 1) {
                read(&s, 1 << 0, 2);
            }
        });
        read(&slot, 1 << 1, 1);
        writer.join().unwrap();
        reader.join().unwrap();
        // All leases are gone and the writer's claim is released.
        assert_eq!(slot.ctl.load(loom::sync::atomic::Ordering::Relaxed), 0);
    });
}

#[test]
fn released_lease_of_a_dead_reader_frees_the_slot() {
    loom::model(|| {
        let slot = Arc::new(Slot {
            ctl: AtomicU64::new(0),
            seq: AtomicU64::new(0),
            data: UnsafeCell::new([0, 0]),
        });
        assert!(write(&slot, 1));
        // A reader pins and "dies" holding the lease.
        assert_eq!(protocol::pin(&slot.ctl, &slot.seq, 1 << 5, 1), Pin::Pinned);
        let s = Arc::clone(&slot);
        let other = thread::spawn(move || {
            read(&s, 1 << 6, 1);
        });
        // The reclaimer releases the dead reader's bit concurrently with a live reader.
        protocol::unpin(&slot.ctl, 1 << 5);
        other.join().unwrap();
        assert!(write(&slot, 2), "no lease is left after reclaim");
    });
}

/// A reader-table entry: its owner word and the resume record of a named fifo reader (the
/// name is compared only while the entry is free or owned, so the record word stands for it).
struct ReaderEntry {
    pid: AtomicU64,
    last_seq: AtomicU64,
}

const OWNER: u64 = 7;

/// A registrar of the entry's name: waits until the entry is free and claims it; `Some(record)`
/// if it got the entry, `None` if the other registrar did.
fn register(e: &ReaderEntry, ctl: &AtomicU64, me: u64, other: u64) -> Option<u64> {
    use loom::sync::atomic::Ordering::{Acquire, Relaxed};
    loop {
        match e.pid.load(Acquire) {
            0 => {
                if protocol::claim_entry(&e.pid, me) {
                    // The previous owner's record and the release of its leases are visible.
                    assert_eq!(ctl.load(Relaxed) & 1, 0, "the old lease is released before the claim");
                    return Some(e.last_seq.load(Relaxed));
                }
            }
            p if p == other => return None,
            _ => thread::yield_now(),
        }
    }
}

/// One attempt to take the entry (no spinning, so that loom can explore every interleaving
/// of two registrars and the owner); `Some(record)` if it got it.
fn try_register(e: &ReaderEntry, ctl: &AtomicU64, me: u64) -> Option<u64> {
    use loom::sync::atomic::Ordering::Relaxed;
    if !protocol::claim_entry(&e.pid, me) {
        return None;
    }
    assert_eq!(ctl.load(Relaxed) & 1, 0, "the old lease is released before the claim");
    Some(e.last_seq.load(Relaxed))
}

#[test]
fn a_closed_named_readers_record_goes_to_exactly_one_successor() {
    use loom::sync::atomic::Ordering::Relaxed;
    loom::model(|| {
        let e = Arc::new(ReaderEntry {
            pid: AtomicU64::new(OWNER),
            last_seq: AtomicU64::new(0),
        });
        // The owner holds a lease (bit 0) on a slot.
        let ctl = Arc::new(AtomicU64::new(1));
        let (e1, c1) = (Arc::clone(&e), Arc::clone(&ctl));
        let owner = thread::spawn(move || {
            // Delivers entry 5, then closes: releases its lease, keeps the record, frees.
            e1.last_seq.store(5, Relaxed);
            protocol::unpin(&c1, 1);
            protocol::free_entry(&e1.pid);
        });
        let (e2, c2) = (Arc::clone(&e), Arc::clone(&ctl));
        let a = thread::spawn(move || try_register(&e2, &c2, 100));
        let b = try_register(&e, &ctl, 200);
        owner.join().unwrap();
        let a = a.join().unwrap();
        assert!(!(a.is_some() && b.is_some()), "at most one successor takes the entry");
        for got in [a, b].into_iter().flatten() {
            assert_eq!(got, 5, "a successor resumes after the owner's last delivered entry");
        }
        if a.is_none() && b.is_none() {
            // Both came too early: the entry is free with the record for the next one.
            assert_eq!(try_register(&e, &ctl, 300), Some(5));
        }
    });
}

#[test]
fn a_dead_readers_entry_is_reclaimed_once_and_then_claimed() {
    use loom::sync::atomic::Ordering::Relaxed;
    loom::model(|| {
        // A dead owner left record 9 and a lease (bit 0).
        let e = Arc::new(ReaderEntry {
            pid: AtomicU64::new(OWNER),
            last_seq: AtomicU64::new(9),
        });
        let ctl = Arc::new(AtomicU64::new(1));
        let reclaim = |e: &ReaderEntry, ctl: &AtomicU64| {
            if protocol::begin_reclaim(&e.pid, OWNER) {
                protocol::unpin(ctl, 1);
                protocol::free_entry(&e.pid);
                true
            } else {
                false
            }
        };
        let (e1, c1) = (Arc::clone(&e), Arc::clone(&ctl));
        let r1 = thread::spawn(move || reclaim(&e1, &c1));
        let (e2, c2) = (Arc::clone(&e), Arc::clone(&ctl));
        let successor = thread::spawn(move || register(&e2, &c2, 100, u64::MAX - 1));
        let r2 = reclaim(&e, &ctl);
        let r1 = r1.join().unwrap();
        assert!(r1 != r2, "exactly one reclaimer releases the dead reader's bits");
        assert_eq!(successor.join().unwrap(), Some(9), "the successor gets the record");
        assert_eq!(e.pid.load(Relaxed), 100);
        assert_eq!(ctl.load(Relaxed), 0);
    });
}
