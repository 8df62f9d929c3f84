//! The obstacle registry's state: each world's obstacles, validated and versioned.
//!
//! Versions: a world's version strictly increases with every accepted update, and never
//! repeats, also across restarts: the next version is `max(previous + 1, now in µs since the
//! Unix epoch)`. So a registry restarted without its state file cannot hand out a version a
//! corrector has cached for other obstacles. With a state file (written atomically after every
//! change) a restarted registry serves exactly the scenes it had; without one, a world it has
//! lost answers `UNKNOWN_WORLD` (never an empty scene) and its worker publishes it again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ikinqp::Obstacle;
use ikq_common::convert::{invalid, obstacle_from_proto, obstacle_to_proto, validate};
use ikq_proto::{ErrorCode, Scene, SceneUpdate};
use serde::{Deserialize, Serialize};

/// The service's config file (TOML); flags override it.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Persist every world here (JSON, atomically replaced); absent = in memory only.
    pub state_file: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct World {
    version: u64,
    obstacles: Vec<Obstacle>,
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct State {
    worlds: BTreeMap<String, World>,
}

/// Every world's obstacles.
#[derive(Debug, Default)]
pub struct Registry {
    state: State,
    state_file: Option<PathBuf>,
}

fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

fn unknown_world(world: &str, known: &BTreeMap<String, World>) -> ikq_proto::Error {
    let mut names: Vec<&str> = known.keys().map(String::as_str).take(20).collect();
    if known.len() > names.len() {
        names.push("...");
    }
    ikq_proto::Error::new(
        ErrorCode::UnknownWorld,
        "world",
        format!(
            "no scene for world {world:?}; known: [{}]",
            names.join(", ")
        ),
    )
}

impl Registry {
    /// An in-memory registry.
    pub fn in_memory() -> Self {
        Self::default()
    }

    /// A registry persisted in `path`, loading what it holds. A file that exists but cannot be
    /// read is an error: better refuse to start than serve empty scenes.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let state = if path.exists() {
            let text = std::fs::read_to_string(path)?;
            let state: State = serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("corrupt state file {}: {e}", path.display()))?;
            for (name, world) in &state.worlds {
                validate(&world.obstacles).map_err(|e| {
                    anyhow::anyhow!("state file {}: world {name}: {e}", path.display())
                })?;
            }
            state
        } else {
            State::default()
        };
        Ok(Self {
            state,
            state_file: Some(path.to_owned()),
        })
    }

    pub fn worlds(&self) -> usize {
        self.state.worlds.len()
    }

    /// The current scene of `world`, or `UNKNOWN_WORLD`.
    pub fn snapshot(&self, world: &str) -> Result<Scene, ikq_proto::Error> {
        let w = self
            .state
            .worlds
            .get(world)
            .ok_or_else(|| unknown_world(world, &self.state.worlds))?;
        Ok(to_scene(world, w))
    }

    /// Validate and apply an update atomically (all or nothing), stamping a new version.
    pub fn apply(&mut self, world: &str, update: &SceneUpdate) -> Result<Scene, ikq_proto::Error> {
        ikq_proto::keys::check_chunk("world", world)
            .map_err(|e| invalid("world", e.to_string()))?;
        let current = self.state.worlds.get(world);
        let mut obstacles = match (update.replace, current) {
            (false, Some(w)) => w.obstacles.clone(),
            _ => Vec::new(),
        };
        for (i, id) in update.remove_ids.iter().enumerate() {
            let Some(at) = obstacles.iter().position(|o| &o.id == id) else {
                let ids: Vec<&str> = obstacles.iter().map(|o| o.id.as_str()).collect();
                return Err(invalid(
                    format!("remove_ids[{i}]"),
                    format!("no obstacle {id:?} in world {world:?}; present: {ids:?}"),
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
        let version = current
            .map_or(0, |w| w.version)
            .saturating_add(1)
            .max(now_us());
        let new = World { version, obstacles };
        let previous = self.state.worlds.insert(world.to_owned(), new);
        if let Err(e) = self.persist() {
            // Keep memory and disk in agreement: undo, and say why.
            match previous {
                Some(p) => self.state.worlds.insert(world.to_owned(), p),
                None => self.state.worlds.remove(world),
            };
            return Err(ikq_proto::Error::new(
                ErrorCode::Internal,
                "",
                format!("cannot persist the registry: {e}"),
            ));
        }
        self.snapshot(world)
    }

    fn persist(&self) -> std::io::Result<()> {
        let Some(path) = &self.state_file else {
            return Ok(());
        };
        let tmp = path.with_extension("tmp");
        let text = serde_json::to_string(&self.state).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, path)
    }
}

fn to_scene(world: &str, w: &World) -> Scene {
    Scene {
        world: world.to_owned(),
        version: w.version,
        obstacles: w.obstacles.iter().map(obstacle_to_proto).collect(),
    }
}

/// Serve `scene_update` and `scene_snapshot` for every world until `stop` resolves; publish
/// every accepted update on `scene_changes(world)`.
pub async fn serve(
    session: &zenoh::Session,
    mut registry: Registry,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    use ikq_common::{payload, reply_err, reply_ok};
    use ikq_proto::keys;
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let updates = session
        .declare_queryable(keys::scene_update_all())
        .await
        .map_err(err)?;
    let snapshots = session
        .declare_queryable(keys::scene_snapshot_all())
        .await
        .map_err(err)?;
    // Announced only once the queryables exist, so "alive" means "answering".
    let _alive = ikq_common::announce(session, "registry", &ikq_common::instance_id()).await?;
    tracing::info!(worlds = registry.worlds(), "registry serving");
    tokio::pin!(stop);
    loop {
        tokio::select! {
            q = updates.recv_async() => {
                let Ok(query) = q else { break };
                let Some(world) = keys::world_of(query.key_expr().as_str()) else {
                    reply_err(&query, &invalid("world", "not a plain key chunk")).await;
                    continue;
                };
                let result = ikq_proto::decode::<SceneUpdate>("SceneUpdate", &payload(&query))
                    .and_then(|u| registry.apply(world, &u));
                match result {
                    Ok(scene) => {
                        tracing::debug!(world, version = scene.version, n = scene.obstacles.len(), "scene updated");
                        reply_ok(&query, &scene).await;
                        publish(session, &scene).await;
                    }
                    Err(e) => {
                        tracing::warn!(world, error = %e, "update refused");
                        reply_err(&query, &e).await;
                    }
                }
            }
            q = snapshots.recv_async() => {
                let Ok(query) = q else { break };
                let result = match keys::world_of(query.key_expr().as_str()) {
                    Some(world) => registry.snapshot(world),
                    None => Err(invalid("world", "not a plain key chunk")),
                };
                match result {
                    Ok(scene) => reply_ok(&query, &scene).await,
                    Err(e) => reply_err(&query, &e).await,
                }
            }
            () = &mut stop => break,
        }
    }
    tracing::info!("registry stopped");
    Ok(())
}

async fn publish(session: &zenoh::Session, scene: &Scene) {
    use ikq_proto::Message;
    let Ok(key) = ikq_proto::keys::scene_changes(&scene.world) else {
        return;
    };
    let put = session
        .put(key, scene.encode_to_vec())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await;
    if let Err(e) = put {
        tracing::warn!("cannot publish scene change: {e}");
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
        let mut r = Registry::in_memory();
        let e = r.snapshot("w1").unwrap_err();
        assert_eq!(e.code, ErrorCode::UnknownWorld as i32);
        let v1 = r.apply("w1", &upsert(red(0.0))).unwrap().version;
        let v2 = r.apply("w1", &upsert(red(0.1))).unwrap().version;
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
            )
            .unwrap();
        assert!(removed.version > v2 && removed.obstacles.is_empty());
    }

    #[test]
    fn a_bad_update_changes_nothing() {
        let mut r = Registry::in_memory();
        let good = r.apply("w", &upsert(red(0.0))).unwrap();
        let mut bad = red(0.0);
        bad.id = "blue".into();
        bad.half_extents_m[2] = -1.0;
        let e = r.apply("w", &upsert(bad)).unwrap_err();
        assert_eq!(e.code, ErrorCode::InvalidArgument as i32);
        let mut nan = red(0.0);
        nan.center_m[1] = f64::NAN;
        assert!(r.apply("w", &upsert(nan)).is_err());
        let mut short = red(0.0);
        short.center_m.pop();
        assert_eq!(
            r.apply("w", &upsert(short)).unwrap_err().field,
            "upsert[0].center_m"
        );
        let missing = SceneUpdate {
            remove_ids: vec!["nope".into()],
            ..Default::default()
        };
        assert!(r.apply("w", &missing).is_err());
        assert!(r.apply("a/b", &upsert(red(0.0))).is_err());
        assert_eq!(r.snapshot("w").unwrap(), good);
    }

    #[test]
    fn a_reopened_registry_serves_what_it_had() {
        let dir = std::env::temp_dir().join(format!("ikq-registry-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.json");
        let _ = std::fs::remove_file(&path);
        let before = {
            let mut r = Registry::open(&path).unwrap();
            r.apply("w", &upsert(red(0.2))).unwrap()
        };
        let mut r = Registry::open(&path).unwrap();
        assert_eq!(r.snapshot("w").unwrap(), before);
        assert!(r.apply("w", &upsert(red(0.3))).unwrap().version > before.version);
        std::fs::write(&path, "{not json").unwrap();
        assert!(Registry::open(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
