//! The session table: live sessions by id, each behind its own lock (a session's ticks run one
//! at a time; different sessions tick concurrently), an idle TTL after which a session expires,
//! and a cap on live sessions (past it: 503 with `Retry-After`).
//!
//! Expiry is checked on every access and swept by [`SessionStore::sweep`] (the server runs it
//! every second). Ids are 128 random bits in hex.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::RngExt;

use super::error::ApiError;
use super::host::HostedSession;
use super::metrics::Metrics;

/// A session slot: the entry behind its lock, and when it was last used.
#[derive(Debug)]
pub struct Slot {
    /// The session.
    pub entry: tokio::sync::Mutex<HostedSession>,
    last_used: Mutex<Instant>,
    removed: std::sync::atomic::AtomicBool,
}

impl Slot {
    /// Marks the slot used now.
    pub fn touch(&self) {
        *self.last_used.lock().expect("slot lock") = Instant::now();
    }

    /// Time since the last use.
    #[must_use]
    pub fn idle(&self) -> Duration {
        self.last_used.lock().expect("slot lock").elapsed()
    }

    /// Whether the session was deleted or expired since this slot was looked up (a tick
    /// evaluated meanwhile must not answer for it).
    #[must_use]
    pub fn removed(&self) -> bool {
        self.removed.load(std::sync::atomic::Ordering::Acquire)
    }

    fn mark_removed(&self) {
        self.removed
            .store(true, std::sync::atomic::Ordering::Release);
    }
}

/// The table.
#[derive(Debug)]
pub struct SessionStore {
    slots: Mutex<HashMap<String, Arc<Slot>>>,
    ttl: Duration,
    cap: usize,
    metrics: Arc<Metrics>,
}

impl SessionStore {
    /// An empty table whose sessions expire after `ttl` idle, at most `cap` live.
    #[must_use]
    pub fn new(ttl: Duration, cap: usize, metrics: Arc<Metrics>) -> Self {
        Self {
            slots: Mutex::new(HashMap::new()),
            ttl,
            cap,
            metrics,
        }
    }

    /// The idle TTL.
    #[must_use]
    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// The cap.
    #[must_use]
    pub fn cap(&self) -> usize {
        self.cap
    }

    /// Live sessions.
    #[must_use]
    pub fn live(&self) -> usize {
        self.slots.lock().expect("session table lock").len()
    }

    /// Adds the session `make` builds for its new id; 503 when the table is full (after
    /// dropping expired ones).
    pub fn insert(&self, make: impl FnOnce(&str) -> HostedSession) -> Result<String, ApiError> {
        let mut slots = self.slots.lock().expect("session table lock");
        if slots.len() >= self.cap {
            self.expire(&mut slots);
        }
        if slots.len() >= self.cap {
            self.metrics.reject("session_cap");
            return Err(ApiError::overloaded(
                format!(
                    "{} live sessions, the most this server keeps (idle ones expire after {} s)",
                    self.cap,
                    self.ttl.as_secs_f64()
                ),
                self.ttl.as_secs().clamp(1, 60) as u32,
            ));
        }
        let id = loop {
            let id = format!("{:032x}", rand::rng().random::<u128>());
            if !slots.contains_key(&id) {
                break id;
            }
        };
        let entry = make(&id);
        slots.insert(
            id.clone(),
            Arc::new(Slot {
                entry: tokio::sync::Mutex::new(entry),
                last_used: Mutex::new(Instant::now()),
                removed: std::sync::atomic::AtomicBool::new(false),
            }),
        );
        self.metrics.sessions_live.set(slots.len() as i64);
        Ok(id)
    }

    /// The live session `id` (marked used); 404 when unknown or expired.
    pub fn get(&self, id: &str) -> Result<Arc<Slot>, ApiError> {
        self.get_idle(id).map(|(slot, _)| slot)
    }

    /// [`Self::get`] with the time the session had been idle before this request.
    pub fn get_idle(&self, id: &str) -> Result<(Arc<Slot>, Duration), ApiError> {
        let mut slots = self.slots.lock().expect("session table lock");
        let slot = match slots.get(id) {
            Some(s) if s.idle() <= self.ttl => Arc::clone(s),
            Some(_) => {
                if let Some(s) = slots.remove(id) {
                    s.mark_removed();
                }
                self.metrics.sessions_expired.inc();
                self.metrics.sessions_live.set(slots.len() as i64);
                return Err(unknown(id));
            }
            None => return Err(unknown(id)),
        };
        let idle = slot.idle();
        slot.touch();
        Ok((slot, idle))
    }

    /// Removes session `id`; 404 when unknown or expired.
    pub fn remove(&self, id: &str) -> Result<(), ApiError> {
        let mut slots = self.slots.lock().expect("session table lock");
        let found = slots.remove(id);
        if let Some(s) = &found {
            s.mark_removed();
        }
        self.metrics.sessions_live.set(slots.len() as i64);
        match found {
            Some(s) if s.idle() <= self.ttl => Ok(()),
            Some(_) => {
                self.metrics.sessions_expired.inc();
                Err(unknown(id))
            }
            None => Err(unknown(id)),
        }
    }

    /// Drops every expired session; how many.
    pub fn sweep(&self) -> usize {
        let mut slots = self.slots.lock().expect("session table lock");
        self.expire(&mut slots)
    }

    fn expire(&self, slots: &mut HashMap<String, Arc<Slot>>) -> usize {
        let before = slots.len();
        slots.retain(|_, s| {
            let keep = s.idle() <= self.ttl;
            if !keep {
                s.mark_removed();
            }
            keep
        });
        let gone = before - slots.len();
        self.metrics.sessions_expired.inc_by(gone as u64);
        self.metrics.sessions_live.set(slots.len() as i64);
        gone
    }
}

fn unknown(id: &str) -> ApiError {
    // The id is echoed only when it is short and printable (it may be any junk).
    let shown: String = id.chars().take(64).filter(|c| !c.is_control()).collect();
    ApiError::not_found(format!("unknown or expired session {shown:?}"))
}
