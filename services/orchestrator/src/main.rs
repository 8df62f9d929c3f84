//! `ikq-orchestrator`: runs experiments as leased episode jobs and writes the results.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use ikq_common::{ZenohArgs, init_logging, load_config, shutdown_signal};
use ikq_orchestrator::experiment::Experiment;
use ikq_orchestrator::jobs::JobTable;
use ikq_orchestrator::launch::{
    Launch, Programs, child_zenoh_flags, free_port, wait_alive, wait_tokens,
};
use ikq_orchestrator::serve::{End, serve};
use ikq_orchestrator::{Config, report, utc_stamp};

/// Runs experiments: hands episode jobs to workers as leases, counts each result exactly
/// once, and writes summary.json, episodes.csv and a Table I-shaped table.md.
#[derive(Parser)]
#[command(name = "ikq-orchestrator", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment on this machine: start the registry, the corrector and K workers,
    /// serve the jobs, write the results, stop everything. Without Zenoh flags everything
    /// talks over loopback (peer mode); with --connect to a router the services join it.
    Run {
        #[command(flatten)]
        common: Common,
        /// Local evaluation workers to start.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
        workers: u32,
        /// The worker program (default: IKQ_WORKER_BIN, else .venv/bin/ikq-worker).
        #[arg(long, value_name = "PATH")]
        worker_cmd: Option<PathBuf>,
        #[command(flatten)]
        rerun: RerunArgs,
    },
    /// Serve an experiment's jobs only; registry, corrector and workers run elsewhere (e.g.
    /// on other machines through a zenohd router).
    Serve {
        #[command(flatten)]
        common: Common,
    },
}

#[derive(Args)]
struct Common {
    /// The experiment file (TOML; see experiments/).
    #[arg(long, value_name = "FILE")]
    experiment: PathBuf,
    /// Output directory (default: a fresh runs/<name>-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Episodes per cell, overriding the file's `episodes`.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    episodes: Option<u32>,
    /// Run name, the key chunk workers lease under (default: <name>-<UTC time>).
    #[arg(long)]
    run: Option<String>,
    /// Orchestrator config file (TOML): grace_s, startup_timeout_s, worker_restarts.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    no_progress: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Watching and recording a run with the rerun bridge (`ikq-rerun`, from IKQ_RERUN_BIN, else
/// .venv-viz/bin/ikq-rerun). Without these flags nothing rerun-related starts.
#[derive(Args, Clone, Default)]
struct RerunArgs {
    /// Watch the run live: start the rerun bridge and spawn a rerun viewer.
    #[arg(long)]
    rerun: bool,
    /// Stream the run to a rerun viewer already running at this URL (e.g.
    /// rerun+http://127.0.0.1:9876/proxy) instead of spawning one.
    #[arg(long, value_name = "URL")]
    rerun_connect: Option<String>,
    /// Record the whole run to this .rrd file, headless (with or without a viewer).
    #[arg(long, value_name = "FILE")]
    rerun_save: Option<PathBuf>,
}

impl RerunArgs {
    /// The bridge's viewer flags, or `None` when no bridge is wanted.
    fn bridge_flags(&self) -> Option<Vec<String>> {
        let mut flags = Vec::new();
        if let Some(url) = &self.rerun_connect {
            flags.extend(["--rerun-connect".to_owned(), url.clone()]);
        } else if self.rerun {
            flags.push("--spawn".to_owned());
        }
        if let Some(file) = &self.rerun_save {
            flags.extend(["--save".to_owned(), file.display().to_string()]);
        }
        (!flags.is_empty()).then_some(flags)
    }
}

struct Prepared {
    started: Instant,
    experiment: Experiment,
    run: String,
    out: PathBuf,
    config: Config,
}

impl Prepared {
    fn table(&self) -> JobTable {
        JobTable::new(
            self.experiment.jobs(&self.run),
            Duration::from_secs_f64(self.experiment.lease_s),
        )
    }
}

fn prepare(c: &Common) -> Result<Prepared> {
    let started = Instant::now();
    let config: Config = load_config(c.config.as_deref())?;
    let mut experiment = Experiment::load(&c.experiment)?;
    if let Some(n) = c.episodes {
        experiment.episodes = n;
    }
    let stamp = utc_stamp(SystemTime::now());
    let run = c
        .run
        .clone()
        .unwrap_or_else(|| format!("{}-{stamp}", experiment.name));
    ikq_proto::keys::check_chunk("run", &run)?;
    let out = c
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run));
    if out.join("summary.json").exists() {
        bail!(
            "{} already holds results; give another --out",
            out.display()
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::copy(&c.experiment, out.join("experiment.toml"))?;
    Ok(Prepared {
        started,
        experiment,
        run,
        out,
        config,
    })
}

fn stats(p: &Prepared, table: &JobTable) -> report::RunStats {
    report::RunStats {
        run: p.run.clone(),
        jobs: table.total(),
        counted: table.done(),
        expired_leases: table.expired,
        duplicate_results: table.duplicates,
        workers: table
            .results()
            .iter()
            .map(|r| r.worker.as_str())
            .collect::<std::collections::HashSet<_>>()
            .len(),
        wall_s: p.started.elapsed().as_secs_f64(),
    }
}

fn finish(p: &Prepared, table: &JobTable, end: End) -> Result<ExitCode> {
    let text = report::write(&p.out, &p.experiment, table.results(), &stats(p, table))?;
    tracing::info!(
        counted = table.done(),
        total = table.total(),
        expired_leases = table.expired,
        duplicate_results = table.duplicates,
        "run ended"
    );
    print!("{text}");
    eprintln!("ikq-orchestrator: results in {}", p.out.display());
    match end {
        End::Finished => Ok(ExitCode::SUCCESS),
        End::Failed(why) => {
            eprintln!("ikq-orchestrator: the run stopped: {why}");
            Ok(ExitCode::FAILURE)
        }
        End::Interrupted => {
            eprintln!(
                "ikq-orchestrator: interrupted with {} of {} episodes",
                table.done(),
                table.total()
            );
            Ok(ExitCode::from(130))
        }
    }
}

async fn run_serve(c: Common) -> Result<ExitCode> {
    let p = prepare(&c)?;
    let session = c.zenoh.open().await?;
    let mut table = p.table();
    eprintln!(
        "ikq-orchestrator: serving run {} ({} episodes)",
        p.run,
        table.total()
    );
    let grace = Duration::from_secs_f64(p.config.grace_s);
    let end = serve(
        &session,
        &p.run,
        &mut table,
        !c.no_progress,
        grace,
        shutdown_signal(),
    )
    .await?;
    finish(&p, &table, end)
}

async fn run_local(
    c: Common,
    workers: u32,
    worker_cmd: Option<PathBuf>,
    rerun: RerunArgs,
) -> Result<ExitCode> {
    let p = prepare(&c)?;
    let programs = Programs::find(worker_cmd)?;
    let user_flags = c.zenoh.mode != ikq_common::Mode::Peer
        || !c.zenoh.connect.is_empty()
        || !c.zenoh.listen.is_empty()
        || c.zenoh.zenoh_config.is_some();
    let mut zenoh = c.zenoh.clone();
    let hub = if user_flags {
        None
    } else {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        zenoh.listen = vec![endpoint.clone()];
        Some(endpoint)
    };
    let flags = child_zenoh_flags(&c.zenoh, hub.as_deref());
    let session = zenoh.open().await?;
    let mut launch = Launch::new(p.out.join("logs"))?;
    let mut args = vec![
        "--state-file".to_owned(),
        p.out.join("registry-state.json").display().to_string(),
    ];
    args.extend(flags.iter().cloned());
    launch.start_service("registry", &programs.registry, args)?;
    let mut args = vec!["serve".to_owned()];
    args.extend(flags.iter().cloned());
    launch.start_service("corrector", &programs.corrector, args)?;
    let startup = Duration::from_secs_f64(p.config.startup_timeout_s);
    if let Err(e) = wait_alive(&session, &mut launch, &["registry", "corrector"], startup).await {
        launch.stop(Duration::ZERO).await;
        return Err(e);
    }
    if let Some(viewer) = rerun.bridge_flags() {
        // Started (and subscribed) before any worker, so it sees every episode from its start.
        let id = format!("{}-rerun", p.run);
        let mut args = vec![
            "--run".to_owned(),
            p.run.clone(),
            "--id".to_owned(),
            id.clone(),
        ];
        args.extend(viewer);
        args.extend(flags.iter().cloned());
        launch.start_service("rerun", &programs.rerun, args)?;
        let token = [("rerun", ikq_proto::keys::alive("rerun", &id)?)];
        if let Err(e) = wait_tokens(&session, &mut launch, &token, startup).await {
            launch.stop(Duration::ZERO).await;
            return Err(e);
        }
    }
    for i in 1..=workers {
        let id = format!("{}-w{i}", p.run);
        let mut args = vec![
            "--run".to_owned(),
            p.run.clone(),
            "--worker-id".to_owned(),
            id,
        ];
        args.extend(flags.iter().cloned());
        launch.start_worker(&format!("worker-{i}"), &programs.worker, args)?;
    }
    let mut table = p.table();
    eprintln!(
        "ikq-orchestrator: run {} — {} episodes on {workers} workers; logs in {}",
        p.run,
        table.total(),
        p.out.join("logs").display()
    );
    let max_restarts = p.config.worker_restarts.unwrap_or(2 * workers);
    let grace = Duration::from_secs_f64(p.config.grace_s);
    let served = {
        let serving = serve(
            &session,
            &p.run,
            &mut table,
            !c.no_progress,
            grace,
            shutdown_signal(),
        );
        let supervising = async {
            loop {
                tokio::time::sleep(Duration::from_millis(500)).await;
                if let Err(e) = launch
                    .check_services()
                    .and_then(|()| launch.revive_workers(max_restarts))
                {
                    return e;
                }
            }
        };
        tokio::select! {
            r = serving => r,
            e = supervising => Err(e),
        }
    };
    launch.stop(Duration::from_secs(10)).await;
    match served {
        Ok(end) => finish(&p, &table, end),
        Err(e) => {
            let _ = report::write(&p.out, &p.experiment, table.results(), &stats(&p, &table));
            Err(e)
        }
    }
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            common,
            workers,
            worker_cmd,
            rerun,
        } => run_local(common, workers, worker_cmd, rerun).await,
        Command::Serve { common } => run_serve(common).await,
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ikq-orchestrator: {e:#}");
            ExitCode::FAILURE
        }
    }
}
