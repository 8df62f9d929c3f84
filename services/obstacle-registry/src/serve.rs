//! The registry over Zenoh: `scene_update` and `scene_snapshot` for every world, and a
//! publication of every accepted update on `scene_changes(world)`.
//!
//! Publications use congestion control `Drop` (SEC-8): a subscriber that stops reading can
//! never stall the registry. Nothing depends on a publication arriving: a corrector that
//! missed one asks for the snapshot of the version a request names.

use ikq_common::convert::invalid;
use ikq_common::scene_auth::SceneKey;
use ikq_common::{bounded_payload, reply_err, reply_ok};
use ikq_proto::{Scene, SceneUpdate, keys};

use crate::{Registry, now_us};

/// Largest `SceneUpdate` payload (bytes): 256 obstacles fit in a fraction of it.
pub const MAX_UPDATE_BYTES: usize = 1024 * 1024;

/// Serve every world until `stop` resolves; with a `key`, every scene sent is signed.
pub async fn serve(
    session: &zenoh::Session,
    mut registry: Registry,
    key: Option<SceneKey>,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    let sign = |mut scene: Scene| {
        if let Some(k) = &key {
            k.sign(&mut scene);
        }
        scene
    };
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
                let result = bounded_payload(&query, MAX_UPDATE_BYTES)
                    .and_then(|bytes| ikq_proto::decode::<SceneUpdate>("SceneUpdate", &bytes))
                    .and_then(|u| registry.apply(world, &u, now_us()))
                    .map(sign);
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
                    Some(world) => registry.snapshot(world).map(sign),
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
    let Ok(key) = keys::scene_changes(&scene.world) else {
        return;
    };
    let put = session
        .put(key, scene.encode_to_vec())
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .await;
    if let Err(e) = put {
        tracing::warn!("cannot publish scene change: {e}");
    }
}
