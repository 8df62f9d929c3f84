//! The registry over Zenoh: `scene_update` and `scene_snapshot` for every world, and a
//! publication of every accepted update on `scene_changes(world)`.
//!
//! Publications use congestion control `Drop` (SEC-8): a subscriber that stops reading can
//! never stall the registry. Nothing depends on a publication arriving: a corrector that
//! missed one asks for the snapshot of the version a request names.

use ikq_common::answer;
use ikq_common::scene_auth::SceneKey;
use ikq_proto::{Scene, SceneUpdate, keys};

use crate::{Registry, now_us};

/// Largest `SceneUpdate` payload (bytes): 256 obstacles fit in a fraction of it.
pub const MAX_UPDATE_BYTES: usize = 1024 * 1024;
/// Largest snapshot request (bytes): the message is empty.
pub const MAX_SNAPSHOT_REQUEST_BYTES: usize = 1024;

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
                let world = keys::world_of(query.key_expr().as_str());
                let mut accepted = None;
                let refused = answer(&query, MAX_UPDATE_BYTES, |bytes| {
                    let world = world.ok_or_else(|| ikq_proto::Error::invalid("world", "not a plain key chunk"))?;
                    let update = ikq_proto::decode::<SceneUpdate>("SceneUpdate", bytes)?;
                    let scene = sign(registry.apply(world, &update, now_us())?);
                    accepted = Some(scene.clone());
                    Ok(scene)
                });
                if let Some(scene) = accepted {
                    tracing::debug!(world = scene.world, version = scene.version, n = scene.obstacles.len(), "scene updated");
                    publish(session, &scene).await;
                }
                if let Some(e) = refused {
                    tracing::warn!(world, error = %e, "update refused");
                }
            }
            q = snapshots.recv_async() => {
                let Ok(query) = q else { break };
                let world = keys::world_of(query.key_expr().as_str());
                answer(&query, MAX_SNAPSHOT_REQUEST_BYTES, |_| match world {
                    Some(world) => registry.snapshot(world).map(sign),
                    None => Err(ikq_proto::Error::invalid("world", "not a plain key chunk")),
                });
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
