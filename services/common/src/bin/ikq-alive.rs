//! `ikq-alive`: exit 0 when a service's liveliness token is on the Zenoh network, 1 when not.
//! Compose uses it as every container's health check (`ikq-alive registry --id-prefix
//! "$(hostname)-"`: this container's own instance), and scripts can wait on it.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use ikq_common::ZenohArgs;

/// Exit 0 when a live instance of SERVICE is announced (on ikq/v1/alive/SERVICE/*), else 1.
#[derive(Parser)]
#[command(name = "ikq-alive", version = ikq_common::build::LONG_VERSION)]
struct Cli {
    /// The service: registry, corrector, orchestrator, worker, rerun.
    service: String,
    /// Count only instances whose id starts with this (e.g. "$(hostname)-": this container).
    #[arg(long, default_value = "")]
    id_prefix: String,
    /// How long to wait for an answer, seconds.
    #[arg(long, default_value_t = 2.0)]
    timeout_s: f64,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

async fn alive(cli: &Cli) -> anyhow::Result<Vec<String>> {
    let timeout = Duration::try_from_secs_f64(cli.timeout_s)
        .map_err(|_| anyhow::anyhow!("--timeout-s must be a positive number of seconds"))?;
    let session = cli.zenoh.open().await?;
    let ids = ikq_common::alive_ids(&session, &cli.service, timeout).await;
    let _ = session.close().await;
    Ok(ids?
        .into_iter()
        .filter(|id| id.starts_with(&cli.id_prefix))
        .collect())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 1)]
async fn main() -> ExitCode {
    let cli = Cli::parse();
    match alive(&cli).await {
        Ok(ids) if !ids.is_empty() => {
            println!("{}: {}", cli.service, ids.join(" "));
            ExitCode::SUCCESS
        }
        Ok(_) => {
            eprintln!("ikq-alive: no live {} instance", cli.service);
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("ikq-alive: {e:#}");
            ExitCode::from(2)
        }
    }
}
