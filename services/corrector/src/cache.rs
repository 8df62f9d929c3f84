//! The corrector's scene cache: each world's obstacles at the newest version the registry
//! published, bounded in size and idle time.
//!
//! SEC-6: a publication is taken only for the world its key names (the payload's `world` must
//! agree) and only if its version is newer than the cached one, so a replayed or forged older
//! scene cannot replace a newer one. Who may publish at all is the router's access control
//! (only the registry's identity may put on `scene/*`); the cache is advisory either way,
//! since every request names the exact version it needs and a miss asks the registry.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ikinqp::geometry::WorldShape;

#[derive(Debug, Clone)]
struct Entry {
    version: u64,
    shapes: Arc<[WorldShape]>,
    last_used: Instant,
}

/// Why a publication was not taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refused {
    /// The payload names another world than its key.
    WorldMismatch { key: String, payload: String },
    /// Not newer than what the cache holds.
    NotNewer { cached: u64, offered: u64 },
}

#[derive(Debug)]
pub struct SceneCache {
    worlds: HashMap<String, Entry>,
    max_worlds: usize,
    idle: Duration,
}

impl SceneCache {
    pub fn new(max_worlds: usize, idle: Duration) -> Self {
        Self {
            worlds: HashMap::new(),
            max_worlds: max_worlds.max(1),
            idle,
        }
    }

    pub fn len(&self) -> usize {
        self.worlds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.worlds.is_empty()
    }

    /// The obstacles of `world` if the cache holds exactly `version`.
    pub fn get(&mut self, world: &str, version: u64, now: Instant) -> Option<Arc<[WorldShape]>> {
        let e = self.worlds.get_mut(world)?;
        if e.version != version {
            return None;
        }
        e.last_used = now;
        Some(e.shapes.clone())
    }

    /// Take a validated scene of `key_world` (the world its key names), if newer.
    pub fn offer(
        &mut self,
        key_world: &str,
        payload_world: &str,
        version: u64,
        shapes: Arc<[WorldShape]>,
        now: Instant,
    ) -> Result<(), Refused> {
        if key_world != payload_world {
            return Err(Refused::WorldMismatch {
                key: key_world.to_owned(),
                payload: payload_world.to_owned(),
            });
        }
        if let Some(e) = self.worlds.get(key_world)
            && e.version >= version
        {
            return Err(Refused::NotNewer {
                cached: e.version,
                offered: version,
            });
        }
        if !self.worlds.contains_key(key_world) && self.worlds.len() >= self.max_worlds {
            self.evict_least_recently_used();
        }
        self.worlds.insert(
            key_world.to_owned(),
            Entry {
                version,
                shapes,
                last_used: now,
            },
        );
        Ok(())
    }

    /// Forget worlds not used for the idle time; returns how many.
    pub fn sweep(&mut self, now: Instant) -> usize {
        let before = self.worlds.len();
        let idle = self.idle;
        self.worlds
            .retain(|_, e| now.saturating_duration_since(e.last_used) <= idle);
        before - self.worlds.len()
    }

    fn evict_least_recently_used(&mut self) {
        let oldest = self
            .worlds
            .iter()
            .min_by_key(|(_, e)| e.last_used)
            .map(|(w, _)| w.clone());
        if let Some(w) = oldest {
            self.worlds.remove(&w);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn shapes() -> Arc<[WorldShape]> {
        Arc::from(Vec::new())
    }

    /// SEC-6: older or equal versions and mismatched worlds never replace a cached scene.
    #[test]
    fn only_newer_scenes_of_the_keyed_world_are_taken() {
        let t = Instant::now();
        let mut c = SceneCache::new(10, Duration::from_secs(60));
        c.offer("w", "w", 5, shapes(), t).unwrap();
        assert!(c.get("w", 5, t).is_some());
        assert_eq!(
            c.offer("w", "w", 4, shapes(), t),
            Err(Refused::NotNewer {
                cached: 5,
                offered: 4
            })
        );
        assert!(matches!(
            c.offer("w", "w", 5, shapes(), t),
            Err(Refused::NotNewer { .. })
        ));
        assert!(matches!(
            c.offer("w", "other", 9, shapes(), t),
            Err(Refused::WorldMismatch { .. })
        ));
        assert!(c.get("w", 5, t).is_some());
        c.offer("w", "w", 6, shapes(), t).unwrap();
        assert!(c.get("w", 5, t).is_none() && c.get("w", 6, t).is_some());
    }

    #[test]
    fn the_cache_stays_bounded_and_forgets_idle_worlds() {
        let t = Instant::now();
        let mut c = SceneCache::new(3, Duration::from_secs(60));
        for i in 0..3 {
            c.offer(
                &format!("w{i}"),
                &format!("w{i}"),
                1,
                shapes(),
                t + Duration::from_secs(i),
            )
            .unwrap();
        }
        c.get("w0", 1, t + Duration::from_secs(5)).unwrap(); // w1 is now the least recent
        c.offer("w3", "w3", 1, shapes(), t + Duration::from_secs(6))
            .unwrap();
        assert_eq!(c.len(), 3);
        assert!(c.get("w1", 1, t).is_none() && c.get("w0", 1, t).is_some());
        // last used: w0 at t (the get above), w2 at t+2, w3 at t+6
        assert_eq!(c.sweep(t + Duration::from_secs(66)), 2);
        assert!(c.get("w3", 1, t).is_some());
    }
}
