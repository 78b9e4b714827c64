//! What both bridges share: their worker threads (one per stream or topic) and the stop flag
//! they poll, and a lock that survives a panicked holder.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Mutex, MutexGuard};
use std::thread::JoinHandle;

use crate::node::RosError;

/// Locks `m`, also when a thread panicked while holding it (the counters stay readable).
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The worker threads of a bridge.
#[derive(Debug, Default)]
pub(crate) struct Workers {
    threads: Vec<JoinHandle<()>>,
}

impl Workers {
    /// Starts `f` on a thread named `name`; `what` names it in the error.
    pub(crate) fn spawn(
        &mut self,
        name: String,
        what: &str,
        f: impl FnOnce() + Send + 'static,
    ) -> Result<(), RosError> {
        let h = std::thread::Builder::new()
            .name(name)
            .spawn(f)
            .map_err(|e| RosError::Zenoh {
                what: format!("spawn the thread of {what}"),
                detail: e.to_string(),
            })?;
        self.threads.push(h);
        Ok(())
    }

    /// Raises `stop` (the flag the threads poll) and waits for every thread.
    pub(crate) fn stop(&mut self, stop: &AtomicBool) {
        stop.store(true, Relaxed);
        for h in self.threads.drain(..) {
            let _ = h.join();
        }
    }
}
