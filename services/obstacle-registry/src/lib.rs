//! The obstacle registry's state: each world's obstacles, validated and versioned.
//!
//! Versions: a world's version strictly increases with every accepted update, and never
//! repeats, also across restarts: the next version is `max(previous + 1, now in µs since the
//! Unix epoch)`. So a registry restarted without its state file cannot hand out a version a
//! corrector has cached for other obstacles. With a state file (a journal fsync'd before every
//! answer, [`journal`]) a restarted registry serves exactly the scenes it had; without one, a
//! world it has lost answers `UNKNOWN_WORLD` (never an empty scene) and its worker publishes it
//! again.
//!
//! Bounded (SEC-8): at most `max_worlds` worlds, `max_worlds_per_identity` per identity (the
//! part of a world's name before its first '.', the same scoping as the router's access
//! control), `MAX_OBSTACLES` obstacles each; an error never lists other worlds.

pub mod journal;
pub mod serve;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use ikq_common::sealed::Seal;
use ikq_proto::{ErrorCode, Scene, SceneUpdate};
use ikq_wire::{obstacle_from_proto, obstacle_to_proto, validate};
use serde::Deserialize;

use crate::journal::{Journal, World};

/// The service's config file (TOML); flags override it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Persist every world here (an append-only journal); absent = in memory only.
    pub state_file: Option<PathBuf>,
    /// Most worlds the registry holds.
    pub max_worlds: usize,
    /// Most worlds one identity (a world name's part before its first '.') may hold.
    pub max_worlds_per_identity: usize,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            state_file: None,
            max_worlds: 100_000,
            max_worlds_per_identity: 10_000,
        }
    }
}

/// A version beyond this in a state file is not one this registry stamped (µs clocks reach it
/// in the year 294 000): refused, so versions can never wrap and repeat.
pub const MAX_VERSION: u64 = u64::MAX / 2;

/// The identity a world belongs to: its name up to the first '.' (as for worker ids).
pub use ikq_proto::keys::identity_of;

/// Every world's obstacles.
#[derive(Debug)]
pub struct Registry {
    worlds: BTreeMap<String, World>,
    per_identity: HashMap<String, usize>,
    journal: Option<Journal>,
    config: Config,
}

/// Microseconds since the Unix epoch: the clock the service passes to [`Registry::apply`].
pub fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

fn unknown_world(world: &str) -> ikq_proto::Error {
    ikq_proto::Error::new(
        ErrorCode::UnknownWorld,
        "world",
        format!("no scene for world {world:?}; publish it (replace) first"),
    )
}

impl Registry {
    /// An in-memory registry.
    pub fn in_memory(config: Config) -> Self {
        Self {
            worlds: BTreeMap::new(),
            per_identity: HashMap::new(),
            journal: None,
            config,
        }
    }

    /// A registry persisted in `config.state_file` (if any), its records sealed with `seal`
    /// (keyed with the scene key where there is one), loading what it holds. A file that exists
    /// but does not check is an error: better refuse to start than serve wrong scenes.
    pub fn open(config: Config, seal: Seal) -> anyhow::Result<Self> {
        let Some(path) = config.state_file.clone() else {
            return Ok(Self::in_memory(config));
        };
        let (journal, worlds) = Journal::open(&path, seal)?;
        check_state(&path, &worlds)?;
        let mut per_identity = HashMap::new();
        for name in worlds.keys() {
            *per_identity
                .entry(identity_of(name).to_owned())
                .or_insert(0) += 1;
        }
        Ok(Self {
            worlds,
            per_identity,
            journal: Some(journal),
            config,
        })
    }

    pub fn worlds(&self) -> usize {
        self.worlds.len()
    }

    /// The current scene of `world`, or `UNKNOWN_WORLD`.
    pub fn snapshot(&self, world: &str) -> Result<Scene, ikq_proto::Error> {
        let w = self.worlds.get(world).ok_or_else(|| unknown_world(world))?;
        Ok(to_scene(world, w))
    }

    /// Validate and apply an update atomically (all or nothing), stamping a new version from
    /// the clock reading `now_us` (µs since the Unix epoch).
    pub fn apply(
        &mut self,
        world: &str,
        update: &SceneUpdate,
        now_us: u64,
    ) -> Result<Scene, ikq_proto::Error> {
        ikq_proto::keys::check_chunk("world", world)
            .map_err(|e| ikq_proto::Error::invalid("world", e.to_string()))?;
        let current = self.worlds.get(world);
        if current.is_none() {
            self.check_room(world)?;
        }
        let mut obstacles = match (update.replace, current) {
            (false, Some(w)) => w.obstacles.clone(),
            _ => Vec::new(),
        };
        for (i, id) in update.remove_ids.iter().enumerate() {
            let Some(at) = obstacles.iter().position(|o| &o.id == id) else {
                return Err(ikq_proto::Error::invalid(
                    format!("remove_ids[{i}]"),
                    format!("no obstacle {id:?} in world {world:?}"),
                ));
            };
            obstacles.remove(at);
        }
        for (i, o) in update.upsert.iter().enumerate() {
            let o = obstacle_from_proto(&format!("upsert[{i}]"), o)?;
            match obstacles.iter_mut().find(|x| x.id == o.id) {
                Some(slot) => *slot = o,
                None => obstacles.push(o),
            }
        }
        validate(&obstacles)?;
        let previous = current.map_or(0, |w| w.version);
        let version = previous
            .checked_add(1)
            .filter(|v| *v <= MAX_VERSION)
            .ok_or_else(|| {
                ikq_proto::Error::new(
                    ErrorCode::Internal,
                    "",
                    format!("world {world:?}: the version space is exhausted"),
                )
            })?
            .max(now_us.min(MAX_VERSION));
        let new = World { version, obstacles };
        if let Some(j) = &mut self.journal {
            j.append(world, &new).map_err(|e| {
                ikq_proto::Error::new(
                    ErrorCode::Internal,
                    "",
                    format!("cannot persist the registry: {e}"),
                )
            })?;
        }
        if self.worlds.insert(world.to_owned(), new).is_none() {
            *self
                .per_identity
                .entry(identity_of(world).to_owned())
                .or_insert(0) += 1;
        }
        self.maybe_compact();
        self.snapshot(world)
    }

    fn check_room(&self, world: &str) -> Result<(), ikq_proto::Error> {
        let full = |what: String| ikq_proto::Error::new(ErrorCode::Unavailable, "world", what);
        if self.worlds.len() >= self.config.max_worlds {
            return Err(full(format!(
                "the registry holds its maximum of {} worlds",
                self.config.max_worlds
            )));
        }
        let id = identity_of(world);
        if self.per_identity.get(id).copied().unwrap_or(0) >= self.config.max_worlds_per_identity {
            return Err(full(format!(
                "identity {id:?} holds its maximum of {} worlds",
                self.config.max_worlds_per_identity
            )));
        }
        Ok(())
    }

    fn maybe_compact(&mut self) {
        let Some(j) = &mut self.journal else { return };
        if j.wants_compaction(self.worlds.len())
            && let Err(e) = j.compact(&self.worlds)
        {
            // The journal is still complete (appends went through); compaction retries later.
            tracing::warn!("cannot compact the state file: {e}");
        }
    }
}

fn check_state(path: &Path, worlds: &BTreeMap<String, World>) -> anyhow::Result<()> {
    for (name, world) in worlds {
        ikq_proto::keys::check_chunk("world", name)
            .map_err(|e| anyhow::anyhow!("state file {}: {e}", path.display()))?;
        validate(&world.obstacles)
            .map_err(|e| anyhow::anyhow!("state file {}: world {name}: {e}", path.display()))?;
        if world.version == 0 || world.version > MAX_VERSION {
            anyhow::bail!(
                "state file {}: world {name}: version {} is not one this registry stamps (1..={MAX_VERSION})",
                path.display(),
                world.version
            );
        }
    }
    Ok(())
}

fn to_scene(world: &str, w: &World) -> Scene {
    Scene {
        world: world.to_owned(),
        version: w.version,
        obstacles: w.obstacles.iter().map(obstacle_to_proto).collect(),
        signature: Vec::new(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn red(x: f64) -> ikq_proto::Obstacle {
        ikq_proto::Obstacle {
            id: "red".into(),
            center_m: vec![x, 0.0, 0.9],
            half_extents_m: vec![0.05, 0.06, 0.1],
            quat_wxyz: vec![1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    fn upsert(o: ikq_proto::Obstacle) -> SceneUpdate {
        SceneUpdate {
            upsert: vec![o],
            ..Default::default()
        }
    }

    #[test]
    fn versions_strictly_increase_and_unknown_worlds_are_errors() {
        let mut r = Registry::in_memory(Config::default());
        let e = r.snapshot("w1").unwrap_err();
        assert_eq!(e.code, ErrorCode::UnknownWorld as i32);
        let v1 = r.apply("w1", &upsert(red(0.0)), now_us()).unwrap().version;
        let v2 = r.apply("w1", &upsert(red(0.1)), now_us()).unwrap().version;
        assert!(v2 > v1);
        let s = r.snapshot("w1").unwrap();
        assert_eq!(
            (s.version, s.obstacles.len(), s.obstacles[0].center_m[0]),
            (v2, 1, 0.1)
        );
        let removed = r
            .apply(
                "w1",
                &SceneUpdate {
                    remove_ids: vec!["red".into()],
                    ..Default::default()
                },
                now_us(),
            )
            .unwrap();
        assert!(removed.version > v2 && removed.obstacles.is_empty());
    }

    #[test]
    fn a_bad_update_changes_nothing() {
        let mut r = Registry::in_memory(Config::default());
        let good = r.apply("w", &upsert(red(0.0)), now_us()).unwrap();
        let mut bad = red(0.0);
        bad.id = "blue".into();
        bad.half_extents_m[2] = -1.0;
        let e = r.apply("w", &upsert(bad), now_us()).unwrap_err();
        assert_eq!(e.code, ErrorCode::InvalidArgument as i32);
        let mut nan = red(0.0);
        nan.center_m[1] = f64::NAN;
        assert!(r.apply("w", &upsert(nan), now_us()).is_err());
        let mut short = red(0.0);
        short.center_m.pop();
        assert_eq!(
            r.apply("w", &upsert(short), now_us()).unwrap_err().field,
            "upsert[0].center_m"
        );
        let missing = SceneUpdate {
            remove_ids: vec!["nope".into()],
            ..Default::default()
        };
        assert!(r.apply("w", &missing, now_us()).is_err());
        assert!(r.apply("a/b", &upsert(red(0.0)), now_us()).is_err());
        assert_eq!(r.snapshot("w").unwrap(), good);
    }

    fn forearm() -> ikq_proto::Obstacle {
        ikq_proto::Obstacle {
            id: "forearm".into(),
            kind: "capsule".into(),
            a_m: vec![-0.3, 0.2, 1.0],
            b_m: vec![-0.1, 0.2, 1.05],
            radius_m: 0.04,
            ..Default::default()
        }
    }

    /// A capsule is kept as sent; a field of the other kind, a missing or negative radius and
    /// an unknown kind are refused naming the field.
    #[test]
    fn capsules_are_kept_and_their_fields_checked() {
        let mut r = Registry::in_memory(Config::default());
        let scene = r.apply("w", &upsert(forearm()), now_us()).unwrap();
        assert_eq!(scene.obstacles, vec![forearm()]);
        let refused = |o: ikq_proto::Obstacle| {
            let mut r = Registry::in_memory(Config::default());
            let e = r.apply("w", &upsert(o), now_us()).unwrap_err();
            assert_eq!(e.code, ErrorCode::InvalidArgument as i32);
            e.field
        };
        let mut with_center = forearm();
        with_center.center_m = vec![0.0, 0.0, 1.0];
        assert_eq!(refused(with_center), "upsert[0].center_m");
        let mut negative = forearm();
        negative.radius_m = -0.04;
        assert_eq!(refused(negative), "upsert[0].radius_m");
        let mut no_radius = forearm();
        no_radius.radius_m = 0.0;
        assert_eq!(refused(no_radius), "upsert[0].radius_m");
        let mut short = forearm();
        short.b_m.pop();
        assert_eq!(refused(short), "upsert[0].b_m");
        let mut sphere = forearm();
        sphere.kind = "sphere".into();
        assert_eq!(refused(sphere), "upsert[0].kind");
        let mut a_box = red(0.0);
        a_box.radius_m = 0.1;
        assert_eq!(refused(a_box), "upsert[0].radius_m");
    }

    /// Velocities (SAFE-14) are kept as sent; a velocity of the other kind, a capsule with one
    /// end's velocity, a short vector, a NaN or a speed beyond 10 m/s are refused naming it.
    #[test]
    fn velocities_are_kept_and_checked() {
        let moving_hand = ikq_proto::Obstacle {
            a_velocity_m_s: vec![0.3, 0.0, 0.0],
            b_velocity_m_s: vec![0.3, 0.1, 0.0],
            ..forearm()
        };
        let cart = ikq_proto::Obstacle {
            kind: "box".into(),
            velocity_m_s: vec![0.0, -0.2, 0.0],
            ..red(0.0)
        };
        for o in [moving_hand.clone(), cart.clone()] {
            let mut r = Registry::in_memory(Config::default());
            assert_eq!(
                r.apply("w", &upsert(o.clone()), now_us())
                    .unwrap()
                    .obstacles,
                vec![o]
            );
        }
        let refused = |o: ikq_proto::Obstacle| {
            let mut r = Registry::in_memory(Config::default());
            r.apply("w", &upsert(o), now_us()).unwrap_err().field
        };
        let one_end = ikq_proto::Obstacle {
            b_velocity_m_s: vec![],
            ..moving_hand.clone()
        };
        assert_eq!(refused(one_end), "upsert[0].b_velocity_m_s");
        let box_velocity = ikq_proto::Obstacle {
            velocity_m_s: vec![0.1, 0.0, 0.0],
            ..moving_hand.clone()
        };
        assert_eq!(refused(box_velocity), "upsert[0].velocity_m_s");
        let ends = ikq_proto::Obstacle {
            a_velocity_m_s: vec![0.1, 0.0, 0.0],
            ..cart.clone()
        };
        assert_eq!(refused(ends), "upsert[0].a_velocity_m_s");
        let short = ikq_proto::Obstacle {
            velocity_m_s: vec![0.1, 0.0],
            ..cart.clone()
        };
        assert_eq!(refused(short), "upsert[0].velocity_m_s");
        let nan = ikq_proto::Obstacle {
            velocity_m_s: vec![0.1, f64::NAN, 0.0],
            ..cart.clone()
        };
        assert_eq!(refused(nan), "upsert[0].velocity_m_s[1]");
        let fast = ikq_proto::Obstacle {
            velocity_m_s: vec![11.0, 0.0, 0.0],
            ..cart
        };
        assert_eq!(refused(fast), "upsert[0].velocity_m_s");
    }

    fn persisted(path: &Path) -> Config {
        Config {
            state_file: Some(path.to_owned()),
            ..Config::default()
        }
    }

    /// SEC-8: caps on worlds, total and per identity; an unknown world's error names no other.
    #[test]
    fn worlds_are_capped_and_errors_do_not_list_other_worlds() {
        let mut r = Registry::in_memory(Config {
            max_worlds: 3,
            max_worlds_per_identity: 2,
            ..Config::default()
        });
        r.apply("alice.1", &upsert(red(0.0)), 1).unwrap();
        r.apply("alice.2", &upsert(red(0.0)), 2).unwrap();
        let e = r.apply("alice.3", &upsert(red(0.0)), 3).unwrap_err();
        assert_eq!(e.code, ErrorCode::Unavailable as i32, "{e}");
        r.apply("alice.1", &upsert(red(0.1)), 4).unwrap(); // updating an existing one is fine
        r.apply("bob.1", &upsert(red(0.0)), 5).unwrap();
        assert!(
            r.apply("carol.1", &upsert(red(0.0)), 6).is_err(),
            "total cap"
        );
        let e = r.snapshot("nobody").unwrap_err();
        assert!(
            !e.message.contains("alice") && !e.message.contains("bob"),
            "{e}"
        );
    }

    /// A clock far ahead, or a state file at the end of the version space, never makes a
    /// version repeat: the update is refused instead.
    #[test]
    fn versions_never_wrap() {
        let mut r = Registry::in_memory(Config::default());
        let v = r.apply("w", &upsert(red(0.0)), u64::MAX).unwrap().version;
        assert_eq!(v, MAX_VERSION);
        let e = r.apply("w", &upsert(red(0.1)), u64::MAX).unwrap_err();
        assert_eq!(e.code, ErrorCode::Internal as i32);
        assert_eq!(r.snapshot("w").unwrap().version, v);
    }

    #[test]
    fn a_reopened_registry_serves_what_it_had() {
        let dir = std::env::temp_dir().join(format!("ikq-registry-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.json");
        let _ = std::fs::remove_file(&path);
        let before = {
            let mut r = Registry::open(persisted(&path), Seal::checksum()).unwrap();
            r.apply("w", &upsert(red(0.2)), now_us()).unwrap()
        };
        let mut r = Registry::open(persisted(&path), Seal::checksum()).unwrap();
        assert_eq!(r.snapshot("w").unwrap(), before);
        assert!(r.apply("w", &upsert(red(0.3)), now_us()).unwrap().version > before.version);
        std::fs::write(&path, "{not json\n\n").unwrap();
        assert!(Registry::open(persisted(&path), Seal::checksum()).is_err());
        let max = format!(
            "{{\"world\":\"w\",\"version\":{},\"obstacles\":[]}}",
            u64::MAX
        );
        let _ = std::fs::remove_file(&path);
        let (mut f, _) = ikq_common::sealed::SealedFile::open(
            &path,
            Seal::checksum(),
            journal::MAX_RECORD_BYTES,
        )
        .unwrap();
        f.append(max.as_bytes()).unwrap();
        assert!(
            Registry::open(persisted(&path), Seal::checksum()).is_err(),
            "u64::MAX is refused"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
