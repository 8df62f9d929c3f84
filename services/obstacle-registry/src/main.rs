//! `ikq-registry`: holds each world's obstacles, validates them, stamps versions, publishes
//! changes and answers snapshot queries over Zenoh.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use ikq_common::scene_auth::SceneKey;
use ikq_common::sealed::Seal;
use ikq_common::{ZenohArgs, init_logging, load_config, shutdown_signal};
use ikq_obstacle_registry::serve::serve;
use ikq_obstacle_registry::{Config, Registry};

/// The obstacle registry: every world's obstacles, validated and versioned, over Zenoh.
///
/// Queryables: ikq/v1/registry/<world>/update (SceneUpdate -> Scene) and
/// ikq/v1/registry/<world>/snapshot (-> Scene); publishes ikq/v1/scene/<world>.
#[derive(Parser)]
#[command(name = "ikq-registry", version = ikq_common::build::LONG_VERSION)]
struct Cli {
    /// Config file (TOML): `state_file = "path"`, `max_worlds`, `max_worlds_per_identity`.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Persist every world in this journal file (sealed records, fsync'd per update; keyed with
    /// the scene key where one is given; overrides the config); without one a restarted
    /// registry knows no world until workers publish again.
    #[arg(long, value_name = "FILE")]
    state_file: Option<PathBuf>,
    /// Sign every scene with the key in this file (64 hex digits, shared with the corrector's
    /// `--scene-key`), so a corrector accepts scenes only from this registry.
    #[arg(long, value_name = "FILE")]
    scene_key: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 1)]
async fn main() -> Result<()> {
    init_logging();
    let cli = Cli::parse();
    let mut config: Config = load_config(cli.config.as_deref())?;
    if cli.state_file.is_some() {
        config.state_file = cli.state_file;
    }
    if config.max_worlds == 0 || config.max_worlds_per_identity == 0 {
        anyhow::bail!("max_worlds and max_worlds_per_identity must be >= 1");
    }
    let key = cli.scene_key.as_deref().map(SceneKey::load).transpose()?;
    let seal = key
        .as_ref()
        .map_or_else(Seal::checksum, SceneKey::state_seal);
    let registry = Registry::open(config, seal)?;
    let session = cli.zenoh.open().await?;
    serve(&session, registry, key, shutdown_signal()).await
}
