//! `ikq-orchestrator`: runs experiments as leased episode jobs and writes the results (the
//! commands' work is in `ikq_orchestrator::run`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ikq_common::init_logging;
use ikq_orchestrator::run::{Common, RerunArgs, run_check, run_local, run_serve};

/// Runs experiments: hands episode jobs to workers as leases, counts each result exactly
/// once, and writes summary.json, episodes.csv and a Table I-shaped table.md.
#[derive(Parser)]
#[command(name = "ikq-orchestrator", version = ikq_common::build::LONG_VERSION)]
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
        /// The policy the workers run: a .npz actor or module:factory (a module on
        /// PYTHONPATH); overrides the experiment's `policy`; default: the robot's shipped one.
        #[arg(long, value_name = "SPEC")]
        policy: Option<String>,
        #[command(flatten)]
        rerun: RerunArgs,
    },
    /// Check an experiment without starting anything: the file, every scenario with the
    /// workers' own parser (each broken one named by file and field), and the policy with the
    /// workers' own loader. `run` does the same before it starts anything.
    Check {
        /// The experiment file (TOML; see experiments/).
        #[arg(long, value_name = "FILE")]
        experiment: PathBuf,
        /// The worker program whose parser checks the scenarios (default: as for `run`).
        #[arg(long, value_name = "PATH")]
        worker_cmd: Option<PathBuf>,
        /// The policy the workers would run (as for `run`; overrides the experiment's).
        #[arg(long, value_name = "SPEC")]
        policy: Option<String>,
    },
    /// Serve an experiment's jobs only; registry, corrector and workers run elsewhere (e.g.
    /// on other machines through a zenohd router).
    Serve {
        #[command(flatten)]
        common: Common,
    },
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
            policy,
            rerun,
        } => run_local(common, workers, worker_cmd, policy, rerun).await,
        Command::Check {
            experiment,
            worker_cmd,
            policy,
        } => run_check(&experiment, worker_cmd, policy),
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
