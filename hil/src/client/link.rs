//! The state the client's Zenoh callbacks fill and its drivers read: one lock, and a
//! condition the drivers wait on until what they need has come, the robot is lost, or time
//! is up.

use super::Shared;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Instant;

pub(super) struct Link {
    pub(super) shared: Mutex<Shared>,
    pub(super) changed: Condvar,
}

impl Link {
    pub(super) fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(super) fn update(&self, f: impl FnOnce(&mut Shared)) {
        f(&mut self.lock());
        self.changed.notify_all();
    }

    /// Wait until `ready` gives a value, the robot is lost, or `deadline`.
    pub(super) fn wait_for<T>(
        &self,
        deadline: Instant,
        mut ready: impl FnMut(&mut Shared) -> Option<T>,
    ) -> Result<T, String> {
        let mut s = self.lock();
        loop {
            if let Some(why) = &s.lost {
                return Err(why.clone());
            }
            if let Some(v) = ready(&mut s) {
                return Ok(v);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(String::new());
            }
            s = self
                .changed
                .wait_timeout(s, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    pub(super) fn lose(&self, why: String) {
        self.update(|s| {
            s.lost.get_or_insert(why);
        });
    }
}
