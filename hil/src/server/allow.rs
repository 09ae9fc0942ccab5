//! Who may command the robot. Every rmw_zenoh sample carries its publisher's GID, the hash
//! of that publisher's liveliness token; the token names the Zenoh session (its zid). The
//! robot watches every publisher token of its domain and so knows, for each GID, whose it is;
//! a command whose publisher is not on the allow-list is refused, counted and logged.
//!
//! This tells honest controllers apart (a second lab tool left running, a colleague's
//! session); it does not stop a peer that forges attachments. Against that, mutual TLS keeps
//! every peer without the lab's certificate off the network.

use crate::HilError;
use crate::keys::gid_of;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use zenoh::Wait;
use zenoh::sample::SampleKind;

/// The zids of the publishers seen, by GID.
#[derive(Clone, Default)]
pub(super) struct Senders {
    by_gid: Arc<Mutex<HashMap<[u8; 16], String>>>,
}

impl Senders {
    /// Watch the publisher tokens of `domain` on `session`; the subscriber must be kept.
    pub(super) fn watch(
        &self,
        session: &zenoh::Session,
        domain: u32,
    ) -> Result<zenoh::pubsub::Subscriber<()>, HilError> {
        let map = self.by_gid.clone();
        let key = format!("@ros2_lv/{domain}/*/*/*/MP/**");
        session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .callback(move |sample| {
                let token = sample.key_expr().as_str();
                // @ros2_lv/<domain>/<zid>/<nid>/<id>/MP/…
                let Some(zid) = token.split('/').nth(2) else {
                    return;
                };
                let mut m = map.lock().unwrap_or_else(|p| p.into_inner());
                match sample.kind() {
                    SampleKind::Put => {
                        m.insert(gid_of(token), zid.to_string());
                    }
                    SampleKind::Delete => {
                        m.remove(&gid_of(token));
                    }
                }
            })
            .wait()
            .map_err(|e| HilError::Transport(format!("liveliness {key}: {e}")))
    }

    /// The zid of the publisher with `gid`, once its token has been seen.
    pub(super) fn zid_of(&self, gid: &[u8; 16]) -> Option<String> {
        self.by_gid
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(gid)
            .cloned()
    }
}
