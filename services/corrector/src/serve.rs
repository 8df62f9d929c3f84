//! `ikq-corrector serve`: the corrector behind a Zenoh queryable.
//!
//! Each request names its world and the scene version the worker published last. The
//! corrector answers from exactly that version: from its cache (kept fresh by the registry's
//! publications) or, on a miss, from a snapshot it asks the registry for. If the registry has
//! another version, or none, or does not answer, the request gets a typed error and no
//! trajectory; the worker holds and publishes again. Requests are handled concurrently; a bad
//! one gets a typed error and nothing else changes.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ikinqp::geometry::BoxShape;
use ikinqp::{Corrector, Request};
use ikq_common::convert::{
    invalid, joints, obstacle_from_proto, params_from_proto, reply_from_correction, validate,
};
use ikq_common::{payload, reply_err, reply_ok};
use ikq_proto::{CorrectionReply, CorrectionRequest, ErrorCode, Scene, keys};
use serde::Deserialize;

/// The service's config file (TOML); flags override it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeConfig {
    /// How long to wait for the registry's snapshot on a cache miss.
    pub registry_timeout_s: f64,
    /// Log latency percentiles this often (0 = only at shutdown).
    pub metrics_interval_s: f64,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            registry_timeout_s: 0.5,
            metrics_interval_s: 10.0,
        }
    }
}

#[derive(Clone)]
struct CachedScene {
    version: u64,
    boxes: Arc<Vec<BoxShape>>,
}

/// Solve and handling latencies, logged as percentiles.
#[derive(Default)]
struct Metrics {
    solve_us: Vec<f64>,
    handle_us: Vec<f64>,
    errors: u64,
    fetches: u64,
}

impl Metrics {
    fn log(&mut self, window: &str) {
        let mut solve = std::mem::take(&mut self.solve_us);
        let mut handle = std::mem::take(&mut self.handle_us);
        solve.sort_by(f64::total_cmp);
        handle.sort_by(f64::total_cmp);
        let p = |v: &[f64], q| crate::percentile(v, q);
        tracing::info!(
            window,
            requests = handle.len(),
            errors = self.errors,
            registry_fetches = self.fetches,
            solve_p50_us = p(&solve, 50.0),
            solve_p99_us = p(&solve, 99.0),
            handle_p50_us = p(&handle, 50.0),
            handle_p99_us = p(&handle, 99.0),
            "corrector latency"
        );
        self.errors = 0;
        self.fetches = 0;
    }
}

struct Service {
    session: zenoh::Session,
    corrector: Corrector,
    config: ServeConfig,
    cache: Mutex<HashMap<String, CachedScene>>,
    metrics: Mutex<Metrics>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A scene message as validated collision boxes.
fn scene_boxes(scene: &Scene) -> Result<Vec<BoxShape>, ikq_proto::Error> {
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| obstacle_from_proto(&format!("obstacles[{i}]"), o))
        .collect::<Result<Vec<_>, _>>()?;
    validate(&obstacles)
}

impl Service {
    fn remember(&self, scene: &Scene) {
        match scene_boxes(scene) {
            Ok(boxes) => {
                let mut cache = lock(&self.cache);
                let newer = cache
                    .get(&scene.world)
                    .is_none_or(|c| c.version != scene.version);
                if newer {
                    cache.insert(
                        scene.world.clone(),
                        CachedScene {
                            version: scene.version,
                            boxes: Arc::new(boxes),
                        },
                    );
                }
            }
            Err(e) => tracing::warn!(world = scene.world, error = %e, "ignoring an invalid scene"),
        }
    }

    async fn fetch(&self, world: &str) -> Result<Scene, ikq_proto::Error> {
        lock(&self.metrics).fetches += 1;
        let key = keys::scene_snapshot(world).map_err(|e| invalid("world", e.to_string()))?;
        let unavailable = |why: String| ikq_proto::Error::new(ErrorCode::Unavailable, "", why);
        let replies = self
            .session
            .get(key)
            .timeout(Duration::from_secs_f64(self.config.registry_timeout_s))
            .await
            .map_err(|e| unavailable(format!("cannot ask the registry: {e}")))?;
        let Ok(reply) = replies.recv_async().await else {
            return Err(unavailable(format!(
                "the registry did not answer within {} s",
                self.config.registry_timeout_s
            )));
        };
        match reply.result() {
            Ok(sample) => ikq_proto::decode::<Scene>("Scene", &sample.payload().to_bytes()),
            Err(e) => Err(
                ikq_proto::decode::<ikq_proto::Error>("Error", &e.payload().to_bytes())
                    .unwrap_or_else(|e| e),
            ),
        }
    }

    /// The obstacles of `world` at exactly `version`.
    async fn scene(
        &self,
        world: &str,
        version: u64,
    ) -> Result<Arc<Vec<BoxShape>>, ikq_proto::Error> {
        if let Some(c) = lock(&self.cache).get(world)
            && c.version == version
        {
            return Ok(c.boxes.clone());
        }
        let scene = self.fetch(world).await?;
        self.remember(&scene);
        if scene.version != version {
            let which = if scene.version > version {
                "newer"
            } else {
                "older"
            };
            return Err(ikq_proto::Error::new(
                ErrorCode::SceneVersionMismatch,
                "scene_version",
                format!(
                    "world {world:?}: the request needs version {version}, the registry has the {which} {}; publish the scene again",
                    scene.version
                ),
            ));
        }
        Ok(Arc::new(scene_boxes(&scene)?))
    }

    async fn handle(&self, bytes: &[u8]) -> Result<CorrectionReply, ikq_proto::Error> {
        let req: CorrectionRequest = ikq_proto::decode("CorrectionRequest", bytes)?;
        keys::check_chunk("world", &req.world).map_err(|e| invalid("world", e.to_string()))?;
        if req.scene_version == 0 {
            return Err(invalid(
                "scene_version",
                "must name a version the registry stamped (> 0)",
            ));
        }
        let q0 = joints("q0_rad", &req.q0_rad)?;
        let qd0 = joints("qd0_rad_s", &req.qd0_rad_s)?;
        let q1 = joints("q1_rad", &req.q1_rad)?;
        let q_last_safe = if req.q_last_safe_rad.is_empty() {
            None
        } else {
            Some(joints("q_last_safe_rad", &req.q_last_safe_rad)?)
        };
        let params = params_from_proto(req.params.as_ref())?;
        let boxes = self.scene(&req.world, req.scene_version).await?;
        let request = Request {
            q0,
            qd0,
            q1,
            q_last_safe,
            obstacles: boxes.as_ref().clone(),
            params,
        };
        let t0 = Instant::now();
        let correction = self.corrector.correct(&request).map_err(|e| match e {
            ikinqp::Error::Invalid { field, reason } => invalid(field, reason),
            other => ikq_proto::Error::new(ErrorCode::Internal, "", other.to_string()),
        })?;
        let solve_us = t0.elapsed().as_secs_f64() * 1e6;
        lock(&self.metrics).solve_us.push(solve_us);
        Ok(reply_from_correction(
            correction,
            solve_us,
            &req.world,
            req.scene_version,
        ))
    }
}

/// Serve corrections until `stop` resolves.
pub async fn serve(
    session: zenoh::Session,
    corrector: Corrector,
    config: ServeConfig,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let service = Arc::new(Service {
        session: session.clone(),
        corrector,
        config: config.clone(),
        cache: Mutex::default(),
        metrics: Mutex::default(),
    });
    let changes = session
        .declare_subscriber(keys::scene_changes_all())
        .await
        .map_err(err)?;
    let queries = session
        .declare_queryable(keys::correct())
        .await
        .map_err(err)?;
    // Announced only once the queryable exists, so "alive" means "answering".
    let _alive = ikq_common::announce(&session, "corrector", &ikq_common::instance_id()).await?;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(
        if config.metrics_interval_s > 0.0 {
            config.metrics_interval_s
        } else {
            1e9
        },
    ));
    tick.tick().await;
    tracing::info!(key = keys::correct(), "corrector serving");
    tokio::pin!(stop);
    loop {
        tokio::select! {
            q = queries.recv_async() => {
                let Ok(query) = q else { break };
                let service = service.clone();
                tokio::spawn(async move {
                    let t0 = Instant::now();
                    let result = service.handle(&payload(&query)).await;
                    match &result {
                        Ok(reply) => reply_ok(&query, reply).await,
                        Err(e) => reply_err(&query, e).await,
                    }
                    let mut m = lock(&service.metrics);
                    m.handle_us.push(t0.elapsed().as_secs_f64() * 1e6);
                    m.errors += u64::from(result.is_err());
                });
            }
            s = changes.recv_async() => {
                let Ok(sample) = s else { break };
                match ikq_proto::decode::<Scene>("Scene", &sample.payload().to_bytes()) {
                    Ok(scene) => service.remember(&scene),
                    Err(e) => tracing::warn!(error = %e, "ignoring a scene publication"),
                }
            }
            _ = tick.tick() => lock(&service.metrics).log("interval"),
            () = &mut stop => break,
        }
    }
    lock(&service.metrics).log("final");
    Ok(())
}
