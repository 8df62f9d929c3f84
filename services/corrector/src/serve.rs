//! `ikq-corrector serve`: the corrector behind a Zenoh queryable.
//!
//! Each request names its world and the scene version the worker published last. The
//! corrector answers from exactly that version: from its cache (kept fresh by the registry's
//! publications) or, on a miss, from a snapshot it asks the registry for. If the registry has
//! another version, or none, or does not answer, the request gets a typed error and no
//! trajectory; the worker holds and publishes again.
//!
//! Hostile or mistaken requests cannot take the service down (SEC-1..SEC-5): payloads are
//! bounded, parameters and geometry range-checked, each request's work is bounded before it is
//! solved, solves run on their own threads behind a bounded queue with a deadline, panics are
//! answered `INTERNAL`, and the liveliness token is withdrawn while solves stop finishing.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ikinqp::geometry::WorldShape;
use ikinqp::{AnyCorrector, Corrector, Params, Request, with_corrector};
use ikq_common::scene_auth::SceneKey;
use ikq_common::{bounded_payload, respond};
use ikq_proto::{CorrectionReply, CorrectionRequest, ErrorCode, Message, Scene, keys};
use ikq_wire::{joints, obstacle_from_proto, params_from_proto, reply_from_correction, validate};
use serde::Deserialize;
use tokio::sync::OwnedSemaphorePermit;
use zenoh::query::Query;

use crate::cache::SceneCache;
use crate::lock;
use crate::pool::{Done, Pool};

/// Largest request payload (bytes); a correction request is a few hundred.
pub const MAX_REQUEST_BYTES: usize = 64 * 1024;
/// Largest scene payload (bytes) taken from a publication or a snapshot.
pub const MAX_SCENE_BYTES: usize = 1024 * 1024;

/// The service's config file (TOML); flags override it. Every value has a range
/// ([`ServeConfig::validate`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeConfig {
    /// How long to wait for the registry's snapshot on a cache miss.
    pub registry_timeout_s: f64,
    /// Log latency percentiles this often (0 = only at shutdown).
    pub metrics_interval_s: f64,
    /// Solver threads.
    pub solve_threads: usize,
    /// Requests that may wait for a solver thread; more are answered `UNAVAILABLE`.
    pub queue_capacity: usize,
    /// Requests being handled at once (decoding, scene lookup, queued, solving).
    pub max_in_flight: usize,
    /// A request not solved this long after it arrived is answered `UNAVAILABLE`.
    pub deadline_s: f64,
    /// Largest `Corrector::work_units` of a request; heavier ones are `INVALID_ARGUMENT`.
    pub max_work_units: u64,
    /// Requests above this many work units are heavy: they never take the first solver
    /// thread, which stays free for ordinary corrections.
    pub heavy_work_units: u64,
    /// Drop the liveliness token when requests wait and no solve finished for this long.
    pub watchdog_s: f64,
    /// Worlds the scene cache keeps (least recently used ones are forgotten first).
    pub cache_max_worlds: usize,
    /// Forget a cached world not used for this long.
    pub cache_idle_s: f64,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            registry_timeout_s: 0.5,
            metrics_interval_s: 10.0,
            solve_threads: 2,
            queue_capacity: 32,
            max_in_flight: 256,
            deadline_s: 0.5,
            max_work_units: crate::MAX_WORK_UNITS,
            heavy_work_units: 20_000,
            watchdog_s: 2.0,
            cache_max_worlds: 4096,
            cache_idle_s: 600.0,
        }
    }
}

impl ServeConfig {
    /// Every value inside its range; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        let seconds = [
            ("registry_timeout_s", self.registry_timeout_s, 0.001, 60.0),
            ("metrics_interval_s", self.metrics_interval_s, 0.0, 86_400.0),
            ("deadline_s", self.deadline_s, 0.001, 60.0),
            ("watchdog_s", self.watchdog_s, 0.1, 3600.0),
            ("cache_idle_s", self.cache_idle_s, 1.0, 1e7),
        ];
        for (key, v, lo, hi) in seconds {
            if !(v >= lo && v <= hi) {
                anyhow::bail!("{key} must be in [{lo}, {hi}] s, got {v}");
            }
        }
        let counts = [
            ("solve_threads", self.solve_threads, 1, 256),
            ("queue_capacity", self.queue_capacity, 1, 1 << 16),
            ("max_in_flight", self.max_in_flight, 1, 1 << 16),
            ("cache_max_worlds", self.cache_max_worlds, 1, 1 << 24),
        ];
        for (key, v, lo, hi) in counts {
            if !(lo..=hi).contains(&v) {
                anyhow::bail!("{key} must be in [{lo}, {hi}], got {v}");
            }
        }
        if self.heavy_work_units == 0 {
            anyhow::bail!("heavy_work_units must be >= 1");
        }
        if !(1..=100 * crate::MAX_WORK_UNITS).contains(&self.max_work_units) {
            anyhow::bail!(
                "max_work_units must be in [1, {}], got {}",
                100 * crate::MAX_WORK_UNITS,
                self.max_work_units
            );
        }
        Ok(())
    }
}

/// Solve and handling latencies, logged as percentiles.
#[derive(Default)]
struct Metrics {
    solve_us: Vec<f64>,
    handle_us: Vec<f64>,
    errors: u64,
    fetches: u64,
}

/// Samples kept between two logs (the rest are counted, not kept).
const MAX_SAMPLES: usize = 100_000;

impl Metrics {
    fn record(v: &mut Vec<f64>, x: f64) {
        if v.len() < MAX_SAMPLES {
            v.push(x);
        }
    }

    fn log(&mut self, window: &str, cached_worlds: usize) {
        let mut solve = std::mem::take(&mut self.solve_us);
        let mut handle = std::mem::take(&mut self.handle_us);
        solve.sort_by(f64::total_cmp);
        handle.sort_by(f64::total_cmp);
        let p = |v: &[f64], q| ikq_common::stats::percentile(v, q);
        tracing::info!(
            window,
            requests = handle.len(),
            errors = self.errors,
            registry_fetches = self.fetches,
            cached_worlds,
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

/// The robots one service corrects for, by model name; a request that names none gets the first.
pub type Robots = Vec<(String, AnyCorrector)>;

struct Service {
    session: zenoh::Session,
    robots: Robots,
    pool: Pool,
    config: ServeConfig,
    cache: Mutex<SceneCache>,
    metrics: Mutex<Metrics>,
    in_flight: Arc<tokio::sync::Semaphore>,
    /// With a key, only scenes the registry signed are used (SEC-6).
    scene_key: Option<SceneKey>,
    params: Mutex<ParamsCache>,
    /// Where a request whose scene must be fetched is handled.
    runtime: tokio::runtime::Handle,
}

/// Distinct parameter messages a service remembers resolved; more and it starts over.
const PARAMS_CACHE_ENTRIES: usize = 64;

/// Parameter messages already resolved over a robot's defaults and validated, by robot and
/// encoded message: a worker sends the same message with every request of a run, and resolving
/// it (serde over the defaults, then every range) was the largest part of the service's own
/// work on a request. Only what validated is kept; anything else is resolved (and refused)
/// again.
#[derive(Debug, Default)]
struct ParamsCache(HashMap<(String, Vec<u8>), Params>);

impl ParamsCache {
    fn resolve(
        &mut self,
        robot: &str,
        message: Option<&ikq_proto::CorrectorParams>,
        defaults: &Params,
    ) -> Result<Params, ikq_proto::Error> {
        let Some(m) = message else {
            return params_from_proto(None, defaults);
        };
        let key = (robot.to_owned(), m.encode_to_vec());
        if let Some(p) = self.0.get(&key) {
            return Ok(p.clone());
        }
        let p = params_from_proto(Some(m), defaults)?;
        if self.0.len() >= PARAMS_CACHE_ENTRIES {
            self.0.clear();
        }
        self.0.insert(key, p.clone());
        Ok(p)
    }
}

/// A request's bytes decoded, with its world and scene version checked.
fn decode_request(bytes: &[u8]) -> Result<CorrectionRequest, ikq_proto::Error> {
    let req: CorrectionRequest = ikq_proto::decode("CorrectionRequest", bytes)?;
    keys::check_chunk("world", &req.world)
        .map_err(|e| ikq_proto::Error::invalid("world", e.to_string()))?;
    if req.scene_version == 0 {
        return Err(ikq_proto::Error::invalid(
            "scene_version",
            "must name a version the registry stamped (> 0)",
        ));
    }
    Ok(req)
}

/// A solve as the reply to `req`.
fn reply_to(
    (correction, solve_us): (ikinqp::Correction, f64),
    req: &CorrectionRequest,
) -> CorrectionReply {
    reply_from_correction(correction, solve_us, &req.world, req.scene_version)
}

/// A scene message as validated collision shapes.
fn scene_shapes(scene: &Scene) -> Result<Vec<WorldShape>, ikq_proto::Error> {
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| obstacle_from_proto(&format!("obstacles[{i}]"), o))
        .collect::<Result<Vec<_>, _>>()?;
    validate(&obstacles)
}

impl Service {
    /// The corrector for the robot a request names (empty: the first served).
    fn robot(&self, name: &str) -> Result<AnyCorrector, ikq_proto::Error> {
        pick_robot(&self.robots, name).cloned()
    }

    fn signed(&self, scene: &Scene) -> bool {
        self.scene_key.as_ref().is_none_or(|k| k.verify(scene))
    }

    /// A publication on the scene-change key: a bounded, decodable scene offered to the cache
    /// ([`Self::remember`]); anything else ignored with a warning.
    fn on_scene_change(&self, sample: &zenoh::sample::Sample) {
        let Some(world) = keys::world_of(sample.key_expr().as_str()) else {
            return;
        };
        let payload = sample.payload().to_bytes();
        if payload.len() > MAX_SCENE_BYTES {
            tracing::warn!(
                world,
                bytes = payload.len(),
                "ignoring an oversized scene publication"
            );
            return;
        }
        match ikq_proto::decode::<Scene>("Scene", &payload) {
            Ok(scene) => self.remember(world, &scene),
            Err(e) => tracing::warn!(error = %e, "ignoring a scene publication"),
        }
    }

    /// Offer a scene received for `key_world` to the cache (SEC-6).
    fn remember(&self, key_world: &str, scene: &Scene) {
        if !self.signed(scene) {
            tracing::warn!(
                world = key_world,
                version = scene.version,
                "ignoring a scene the registry did not sign"
            );
            return;
        }
        match scene_shapes(scene) {
            Ok(shapes) => {
                let offered = lock(&self.cache).offer(
                    key_world,
                    &scene.world,
                    scene.version,
                    Arc::from(shapes),
                    Instant::now(),
                );
                if let Err(why) = offered {
                    tracing::debug!(world = key_world, ?why, "scene not cached");
                }
            }
            Err(e) => tracing::warn!(world = key_world, error = %e, "ignoring an invalid scene"),
        }
    }

    async fn fetch(&self, world: &str) -> Result<Scene, ikq_proto::Error> {
        lock(&self.metrics).fetches += 1;
        let key = keys::scene_snapshot(world)
            .map_err(|e| ikq_proto::Error::invalid("world", e.to_string()))?;
        let unavailable = |why: String| ikq_proto::Error::new(ErrorCode::Unavailable, "", why);
        let replies = self
            .session
            .get(&key)
            .timeout(Duration::from_secs_f64(self.config.registry_timeout_s))
            .await
            .map_err(|e| unavailable(format!("cannot ask the registry: {e}")))?;
        // In peer mode anyone may answer on the snapshot key: take the first reply that is a
        // valid scene of this world (signed, with a key), else report the last problem.
        let mut problem = format!(
            "the registry did not answer within {} s",
            self.config.registry_timeout_s
        );
        while let Ok(reply) = replies.recv_async().await {
            match self.snapshot_of(world, &key, &reply) {
                Ok(scene) => return Ok(scene),
                Err(e) if e.code == ErrorCode::Unavailable as i32 => problem = e.message,
                Err(e) => return Err(e),
            }
        }
        Err(unavailable(problem))
    }

    /// One snapshot reply as the scene of `world`, checked (size, key, world, signature).
    fn snapshot_of(
        &self,
        world: &str,
        key: &str,
        reply: &zenoh::query::Reply,
    ) -> Result<Scene, ikq_proto::Error> {
        let unavailable = |why: String| ikq_proto::Error::new(ErrorCode::Unavailable, "", why);
        let bytes = |p: &zenoh::bytes::ZBytes| {
            let b = p.to_bytes();
            if b.len() > MAX_SCENE_BYTES {
                Err(unavailable(format!(
                    "a snapshot reply is {} bytes",
                    b.len()
                )))
            } else {
                Ok(b.into_owned())
            }
        };
        match reply.result() {
            Ok(sample) if sample.key_expr().as_str() == key => {
                let scene = ikq_proto::decode::<Scene>("Scene", &bytes(sample.payload())?)
                    .map_err(|e| unavailable(e.to_string()))?;
                if !self.signed(&scene) {
                    return Err(unavailable(format!(
                        "the snapshot of {world:?} is not signed by the registry"
                    )));
                }
                if scene.world != world {
                    return Err(unavailable(format!(
                        "the snapshot of {world:?} names world {:?}",
                        scene.world
                    )));
                }
                Ok(scene)
            }
            Ok(sample) => Err(unavailable(format!(
                "a snapshot reply came on {}, not {key}",
                sample.key_expr()
            ))),
            Err(e) => Err(
                ikq_proto::decode::<ikq_proto::Error>("Error", &bytes(e.payload())?)
                    .unwrap_or_else(|e| e),
            ),
        }
    }

    /// The obstacles of `world` at exactly `version`.
    async fn scene(
        &self,
        world: &str,
        version: u64,
    ) -> Result<Arc<[WorldShape]>, ikq_proto::Error> {
        if let Some(shapes) = lock(&self.cache).get(world, version, Instant::now()) {
            return Ok(shapes);
        }
        let scene = self.fetch(world).await?;
        self.remember(world, &scene);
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
        Ok(Arc::from(scene_shapes(&scene)?))
    }

    /// Answer one query: on Zenoh's thread up to the solver's queue, where the request's scene
    /// is cached (the common case; the solver thread that solves it replies), else on the
    /// async runtime, which asks the registry for the scene first. Every request is bounded:
    /// `max_in_flight` at once, its payload, its work, its deadline.
    fn on_query(self: &Arc<Self>, query: Query) {
        let arrived = Instant::now();
        let Ok(permit) = self.in_flight.clone().try_acquire_owned() else {
            let busy = ikq_proto::Error::new(
                ErrorCode::Unavailable,
                "",
                format!(
                    "the corrector is handling {} requests; hold and ask again",
                    self.config.max_in_flight
                ),
            );
            self.answered(&query, &Err(busy), arrived);
            return;
        };
        let decoded = bounded_payload(&query, MAX_REQUEST_BYTES)
            .and_then(|bytes| decode_request(&bytes))
            .and_then(|req| Ok((self.robot(&req.robot)?, req)));
        match decoded {
            Ok((robot, req)) => {
                with_corrector!(robot, c => self.queue(c, req, query, arrived, permit))
            }
            Err(e) => self.answered(&query, &Err(e), arrived),
        }
    }

    /// A decoded request to the solver's queue, or to the async runtime when its scene must be
    /// fetched. `permit` is held until the reply is sent.
    fn queue<const N: usize>(
        self: &Arc<Self>,
        corrector: Arc<Corrector<N>>,
        req: CorrectionRequest,
        query: Query,
        arrived: Instant,
        permit: OwnedSemaphorePermit,
    ) {
        let deadline = arrived + Duration::from_secs_f64(self.config.deadline_s);
        let cached = lock(&self.cache).get(&req.world, req.scene_version, Instant::now());
        let Some(shapes) = cached else {
            let service = self.clone();
            self.runtime.spawn(async move {
                let result = async {
                    let shapes = service.scene(&req.world, req.scene_version).await?;
                    let (request, units) = service.request_for(&corrector, &req, shapes)?;
                    let solved = service
                        .pool
                        .solve(corrector, request, units, deadline)
                        .await?;
                    Ok(reply_to(solved, &req))
                }
                .await;
                service.answered(&query, &result, arrived);
                drop(permit);
            });
            return;
        };
        let (request, units) = match self.request_for(&corrector, &req, shapes) {
            Ok(checked) => checked,
            Err(e) => return self.answered(&query, &Err(e), arrived),
        };
        let service = self.clone();
        let done: Done = Box::new(move |solved| {
            let result = solved.map(|solved| reply_to(solved, &req));
            service.answered(&query, &result, arrived);
            drop(permit);
        });
        self.pool.submit(corrector, request, units, deadline, done);
    }

    /// A decoded request, checked against its robot's corrector (N joints), with its scene:
    /// the library's request and its work units (bounded).
    fn request_for<const N: usize>(
        &self,
        corrector: &Corrector<N>,
        req: &CorrectionRequest,
        obstacles: Arc<[WorldShape]>,
    ) -> Result<(Request<N>, u64), ikq_proto::Error> {
        let q_last_safe = if req.q_last_safe_rad.is_empty() {
            None
        } else {
            Some(joints("q_last_safe_rad", &req.q_last_safe_rad)?)
        };
        let params = lock(&self.params).resolve(
            &req.robot,
            req.params.as_ref(),
            &corrector.default_params(),
        )?;
        let request = Request {
            q0: joints("q0_rad", &req.q0_rad)?,
            qd0: joints("qd0_rad_s", &req.qd0_rad_s)?,
            proposal: ikq_wire::proposal_from_proto(req)?,
            q_last_safe,
            obstacles,
            params,
        };
        let units = crate::check_work(corrector, &request, self.config.max_work_units)
            .map_err(|(field, message)| ikq_proto::Error::invalid(field, message))?;
        Ok((request, units))
    }

    /// Reply `result` (from whichever thread has it) and count it: one lock of the metrics
    /// per request, its solve time read from the reply.
    fn answered(
        &self,
        query: &Query,
        result: &Result<CorrectionReply, ikq_proto::Error>,
        arrived: Instant,
    ) {
        respond(query, result);
        let mut m = lock(&self.metrics);
        Metrics::record(&mut m.handle_us, arrived.elapsed().as_secs_f64() * 1e6);
        match result {
            Ok(reply) => Metrics::record(&mut m.solve_us, reply.solve_time_us),
            Err(_) => m.errors += 1,
        }
    }
}

/// Longest robot name a request may give (a model's name; it is echoed in the error otherwise).
pub const MAX_ROBOT_NAME_BYTES: usize = 64;

/// The corrector of the robot called `name` among `robots`; an empty name is the first.
pub fn pick_robot<'a>(
    robots: &'a Robots,
    name: &str,
) -> Result<&'a AnyCorrector, ikq_proto::Error> {
    if name.len() > MAX_ROBOT_NAME_BYTES {
        return Err(ikq_proto::Error::invalid(
            "robot",
            format!("longer than {MAX_ROBOT_NAME_BYTES} bytes"),
        ));
    }
    if name.is_empty() {
        return robots
            .first()
            .map(|(_, c)| c)
            .ok_or_else(|| ikq_proto::Error::invalid("robot", "this corrector serves no robot"));
    }
    robots
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, c)| c)
        .ok_or_else(|| {
            let served: Vec<&str> = robots.iter().map(|(n, _)| n.as_str()).collect();
            ikq_proto::Error::invalid(
                "robot",
                format!(
                    "{name:?} is not served here (served: {})",
                    served.join(", ")
                ),
            )
        })
}

/// The queryable of corrections addressed to replica `id`. Queries are taken on Zenoh's own
/// thread ([`Service::on_query`]), not through a channel to the service's loop: a correction
/// crosses the receive thread and one solver thread.
async fn take_corrections(
    session: &zenoh::Session,
    service: &Arc<Service>,
    id: &str,
) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let (service, id) = (service.clone(), id.to_owned());
    session
        .declare_queryable(keys::correct())
        .callback(move |query| {
            // A query for another replica: no reply (dropping it ends it for this one).
            if keys::addressed_to(query.parameters().get(keys::REPLICA_PARAM), &id) {
                service.on_query(query);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))
}

/// Serve corrections for `robots` until `stop` resolves; with a `scene_key`, only signed
/// scenes are used.
pub async fn serve(
    session: zenoh::Session,
    robots: Robots,
    config: ServeConfig,
    scene_key: Option<SceneKey>,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    config.validate()?;
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    if robots.is_empty() {
        anyhow::bail!("no robot model to serve");
    }
    let pool = Pool::start(
        config.solve_threads,
        config.queue_capacity,
        config.heavy_work_units,
    )?;
    let health = pool.health().clone();
    let service = Arc::new(Service {
        session: session.clone(),
        robots,
        pool,
        config: config.clone(),
        cache: Mutex::new(SceneCache::new(
            config.cache_max_worlds,
            Duration::from_secs_f64(config.cache_idle_s),
        )),
        metrics: Mutex::default(),
        in_flight: Arc::new(tokio::sync::Semaphore::new(config.max_in_flight)),
        scene_key,
        params: Mutex::default(),
        runtime: tokio::runtime::Handle::current(),
    });
    let changes = session
        .declare_subscriber(keys::scene_changes_all())
        .await
        .map_err(err)?;
    let id = ikq_common::instance_id();
    let _queries = take_corrections(&session, &service, &id).await?;
    // Announced only once the queryable exists, so "alive" means "answering".
    let mut alive = Some(ikq_common::announce(&session, "corrector", &id).await?);
    let watchdog = Duration::from_secs_f64(config.watchdog_s);
    let mut metrics_tick = tokio::time::interval(Duration::from_secs_f64(
        if config.metrics_interval_s > 0.0 {
            config.metrics_interval_s
        } else {
            1e9 // never
        },
    ));
    metrics_tick.tick().await;
    let mut health_tick = tokio::time::interval(Duration::from_millis(200));
    tracing::info!(
        key = keys::correct(),
        threads = config.solve_threads,
        "corrector serving"
    );
    tokio::pin!(stop);
    loop {
        tokio::select! {
            s = changes.recv_async() => {
                let Ok(sample) = s else { break };
                service.on_scene_change(&sample);
            }
            _ = health_tick.tick() => {
                let now = Instant::now();
                let stalled = health.stalled(now, watchdog);
                if stalled && alive.is_some() {
                    tracing::error!(pending = health.pending(), "no solve finished for {} s: withdrawing the liveliness token", config.watchdog_s);
                    if let Some(token) = alive.take() {
                        let _ = token.undeclare().await;
                    }
                } else if !stalled && alive.is_none() {
                    tracing::warn!("solves finish again: announcing the corrector");
                    alive = Some(ikq_common::announce(&session, "corrector", &id).await?);
                }
                lock(&service.cache).sweep(now);
            }
            _ = metrics_tick.tick() => {
                let worlds = lock(&service.cache).len();
                lock(&service.metrics).log("interval", worlds);
            }
            () = &mut stop => break,
        }
    }
    let worlds = lock(&service.cache).len();
    lock(&service.metrics).log("final", worlds);
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn resolved_parameters_are_remembered_only_when_valid() {
        let c = Corrector::<7>::new(ikinqp::RobotModel::load("kinova3").unwrap()).unwrap();
        let defaults = c.default_params();
        let mut cache = ParamsCache::default();
        let mut m = ikq_wire::params_to_proto(&defaults).unwrap();
        m.buffer_m = Some(0.02);
        let first = cache.resolve("", Some(&m), &defaults).unwrap();
        assert_eq!(first.buffer_m, 0.02);
        assert_eq!(cache.resolve("", Some(&m), &defaults).unwrap(), first);
        assert_eq!(cache.0.len(), 1);
        // An out-of-range value is refused every time, and never remembered.
        m.buffer_m = Some(-1.0);
        for _ in 0..2 {
            let e = cache.resolve("", Some(&m), &defaults).unwrap_err();
            assert_eq!(e.field, "params.buffer_m");
        }
        assert_eq!(cache.0.len(), 1);
        // Another robot's defaults are another entry; no message is the defaults.
        m.buffer_m = Some(0.02);
        cache.resolve("panda", Some(&m), &defaults).unwrap();
        assert_eq!(cache.0.len(), 2);
        assert_eq!(cache.resolve("", None, &defaults).unwrap(), defaults);
        // Bounded: past its size it starts over.
        for i in 0..PARAMS_CACHE_ENTRIES {
            m.buffer_m = Some(0.02 + i as f64 * 1e-4);
            cache.resolve("", Some(&m), &defaults).unwrap();
        }
        assert!(cache.0.len() <= PARAMS_CACHE_ENTRIES);
    }

    #[test]
    fn a_request_names_its_robot_or_gets_the_first() {
        let corrector = |name: &str| AnyCorrector::load(name).unwrap();
        let robots: Robots = vec![
            ("kinova3".into(), corrector("kinova3")),
            ("panda".into(), corrector("panda")),
        ];
        assert!(std::ptr::eq(pick_robot(&robots, "").unwrap(), &robots[0].1));
        assert!(std::ptr::eq(
            pick_robot(&robots, "panda").unwrap(),
            &robots[1].1
        ));
        let e = pick_robot(&robots, "ur5e").unwrap_err();
        assert_eq!(e.field, "robot");
        assert!(e.message.contains("served: kinova3, panda"), "{e}");
        assert_eq!(pick_robot(&Vec::new(), "").unwrap_err().field, "robot");
        let forged = "p".repeat(10_000);
        let e = pick_robot(&robots, &forged).unwrap_err();
        assert_eq!(e.field, "robot");
        assert!(
            e.message.len() < 100,
            "the name is not echoed: {}",
            e.message.len()
        );
    }
}
