//! Loom models of the slot protocol ([`syncscan_shm::protocol`]).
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
