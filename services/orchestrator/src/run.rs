//! One run of an experiment, as the binary's two commands do it: prepare the run directory
//! (fresh, or `--resume`d from its journal), serve the jobs, write the results; `run_local`
//! also starts the registry, the corrector, the workers and the rerun bridge on this machine.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, bail};
use clap::Args;
use ikq_common::{ZenohArgs, load_config, shutdown_signal};

use crate::experiment::Experiment;
use crate::jobs::{JobTable, Limits};
use crate::journal::{self, Journal, check_same_experiment};
use crate::launch::{Launch, Programs, child_zenoh_flags, free_port, wait_alive, wait_tokens};
use crate::private::{RunState, state_root};
use crate::serve::{End, serve};
use crate::{Config, report, utc_stamp};
use crate::{RunManifest, jobs_digest};

#[derive(Args)]
pub struct Common {
    /// The experiment file (TOML; see experiments/).
    #[arg(long, value_name = "FILE", required_unless_present = "resume")]
    experiment: Option<PathBuf>,
    /// Continue the run in DIR from its journal: same run name, experiment and episodes; only
    /// the jobs without a result are handed out.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["experiment", "out", "episodes", "run"])]
    resume: Option<PathBuf>,
    /// Output directory (default: a fresh runs/<name>-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Episodes per cell, overriding the file's `episodes`.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    episodes: Option<u32>,
    /// Run name, the key chunk workers lease under (default: <name>-<UTC time>).
    #[arg(long)]
    run: Option<String>,
    /// Orchestrator config file (TOML): grace_s, startup_timeout_s, worker_restarts,
    /// max_leases_per_worker, max_leases_per_identity, max_attempts.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    no_progress: bool,
    /// Where `run` keeps each run's scene key and registry state, outside the results (default:
    /// $IKQ_STATE_DIR, else $XDG_STATE_HOME/ikq, else ~/.local/state/ikq).
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Watching and recording a run with the rerun bridge (`ikq-rerun`, from IKQ_RERUN_BIN, else
/// .venv-viz/bin/ikq-rerun). Without these flags nothing rerun-related starts.
#[derive(Args, Clone, Default)]
pub struct RerunArgs {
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
    started_at: SystemTime,
    experiment_path: PathBuf,
    experiment: Experiment,
    run: String,
    out: PathBuf,
    config: Config,
    table: JobTable,
    journal: Journal,
}

fn new_table(experiment: &Experiment, run: &str, config: &Config) -> JobTable {
    let mut limits = Limits::new(Duration::from_secs_f64(experiment.lease_s));
    limits.max_leases_per_worker = config.max_leases_per_worker;
    limits.max_leases_per_identity = config.max_leases_per_identity;
    limits.max_attempts = config.max_attempts;
    JobTable::new(experiment.jobs(run), limits)
}

/// A fresh run directory, or the one `--resume` names, with its journal replayed.
fn prepare(c: &Common) -> Result<Prepared> {
    let (started, started_at) = (Instant::now(), SystemTime::now());
    let config: Config = load_config(c.config.as_deref())?;
    config.validate()?;
    if let Some(dir) = &c.resume {
        let manifest = RunManifest::read(dir)?;
        let mut experiment = Experiment::load(&manifest.experiment)?;
        experiment.episodes = manifest.episodes;
        check_same_experiment(dir, &manifest.experiment)?;
        if manifest.jobs_digest != jobs_digest(&experiment, &manifest.run) {
            bail!(
                "{} no longer describes the jobs of run {} (the experiment or a scenario changed)",
                manifest.experiment.display(),
                manifest.run
            );
        }
        let mut table = new_table(&experiment, &manifest.run, &config);
        let (journal, records) = Journal::open(dir)?;
        for r in &records {
            table
                .replay(r)
                .map_err(|e| anyhow::anyhow!("{}: {e}", journal.path().display()))?;
        }
        eprintln!(
            "ikq-orchestrator: resuming run {} in {}: {} of {} jobs already have their result",
            manifest.run,
            dir.display(),
            table.done(),
            table.total()
        );
        return Ok(Prepared {
            started,
            started_at,
            experiment_path: manifest.experiment.clone(),
            experiment,
            run: manifest.run,
            out: dir.clone(),
            config,
            table,
            journal,
        });
    }
    let path = c
        .experiment
        .clone()
        .context("give --experiment FILE or --resume DIR")?;
    let mut experiment = Experiment::load(&path)?;
    if let Some(n) = c.episodes {
        experiment.episodes = n;
    }
    let stamp = utc_stamp(started_at);
    let run = c
        .run
        .clone()
        .unwrap_or_else(|| format!("{}-{stamp}", experiment.name));
    ikq_proto::keys::check_chunk("run", &run)?;
    let out = c
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run));
    if out.join("summary.json").exists() || out.join(journal::FILE).exists() {
        bail!(
            "{} already holds a run; give another --out, or --resume {} to continue it",
            out.display(),
            out.display()
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::copy(&path, out.join("experiment.toml"))?;
    RunManifest {
        run: run.clone(),
        experiment: std::fs::canonicalize(&path)?,
        episodes: experiment.episodes,
        jobs_digest: jobs_digest(&experiment, &run),
    }
    .write(&out)?;
    let table = new_table(&experiment, &run, &config);
    let (journal, _) = Journal::open(&out)?;
    Ok(Prepared {
        started,
        started_at,
        experiment_path: std::fs::canonicalize(&path)?,
        experiment,
        run,
        out,
        config,
        table,
        journal,
    })
}

fn stats(p: &Prepared, table: &JobTable) -> report::RunStats {
    report::RunStats {
        run: p.run.clone(),
        jobs: table.total() as u64,
        counted: table.done() as u64,
        expired_leases: table.expired,
        duplicate_results: table.duplicates,
        workers: table
            .results()
            .iter()
            .map(|r| r.worker.as_str())
            .collect::<std::collections::HashSet<_>>()
            .len() as u64,
        refused_messages: table.refused,
        wall_s: p.started.elapsed().as_secs_f64(),
    }
}

fn provenance(p: &Prepared, table: &JobTable) -> ikq_proto::Provenance {
    crate::provenance::collect(&p.out, &p.experiment_path, p.started_at, table.software())
}

/// The failed jobs for a person: one line per scenario and first error (the same broken file
/// fails every job of it the same way), naming the scenario's file.
pub fn failure_lines(experiment: &Experiment, failures: &[crate::jobs::Failure]) -> Vec<String> {
    let mut groups: Vec<(&str, &str, Vec<&str>)> = Vec::new();
    for f in failures {
        let first = f.errors.first().map_or("", String::as_str);
        match groups
            .iter_mut()
            .find(|(s, e, _)| *s == f.scenario && *e == first)
        {
            Some((_, _, jobs)) => jobs.push(&f.job_id),
            None => groups.push((&f.scenario, first, vec![&f.job_id])),
        }
    }
    groups
        .into_iter()
        .map(|(scenario, first, jobs)| {
            let source = experiment
                .scenarios
                .iter()
                .find(|s| s.name == scenario)
                .map_or(scenario, |s| s.source.as_str());
            format!(
                "{} job(s) of scenario {scenario} ({source}) failed on every attempt (e.g. {}); \
                 first error: {first}",
                jobs.len(),
                jobs[0]
            )
        })
        .collect()
}

fn finish(p: &Prepared, table: &JobTable, end: End) -> Result<ExitCode> {
    let text = report::write(
        &p.out,
        &p.experiment,
        table.results(),
        table.failures(),
        &stats(p, table),
        &provenance(p, table),
    )?;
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
        End::Finished if table.failures().is_empty() => Ok(ExitCode::SUCCESS),
        End::Finished => {
            for line in failure_lines(&p.experiment, table.failures()) {
                eprintln!("ikq-orchestrator: {line}");
            }
            eprintln!(
                "ikq-orchestrator: {} of {} jobs failed (recorded in summary.json)",
                table.failures().len(),
                table.total()
            );
            Ok(ExitCode::FAILURE)
        }
        End::Interrupted => {
            eprintln!(
                "ikq-orchestrator: interrupted with {} of {} episodes; continue with --resume {}",
                table.done(),
                table.total(),
                p.out.display()
            );
            Ok(ExitCode::from(130))
        }
    }
}

pub async fn run_serve(c: Common) -> Result<ExitCode> {
    let mut p = prepare(&c)?;
    let session = c.zenoh.open().await?;
    eprintln!(
        "ikq-orchestrator: serving run {} ({} episodes)",
        p.run,
        p.table.total()
    );
    if let Some(policy) = &p.experiment.policy {
        // Workers elsewhere load their own policy; what each ran is in the provenance.
        eprintln!(
            "ikq-orchestrator: the experiment names policy {policy}: start the workers with \
             --policy (compose: IKQ_POLICY) set to it; summary.json records each worker's"
        );
    }
    let grace = Duration::from_secs_f64(p.config.grace_s);
    let run = p.run.clone();
    let end = serve(
        &session,
        &run,
        &mut p.table,
        &mut p.journal,
        !c.no_progress,
        grace,
        shutdown_signal(),
    )
    .await?;
    finish(&p, &p.table, end)
}

/// The policy the workers run: `--policy` (a path relative to the working directory) over the
/// experiment's `policy`; None = the robot's shipped one.
fn the_policy(flag: Option<String>, experiment: &Experiment) -> Result<Option<String>> {
    match flag {
        Some(spec) => crate::experiment::resolve_policy(&spec, std::path::Path::new("."))
            .map(Some)
            .map_err(|e| anyhow::anyhow!("--{e}")),
        None => Ok(experiment.policy.clone()),
    }
}

/// `ikq-orchestrator check`: the experiment file and every scenario, nothing started.
pub fn run_check(
    experiment: &std::path::Path,
    worker_cmd: Option<PathBuf>,
    policy: Option<String>,
) -> Result<ExitCode> {
    let started = Instant::now();
    let e = Experiment::load(experiment)?;
    let programs = Programs::find(worker_cmd)?;
    let policy = the_policy(policy, &e)?;
    crate::check::check_scenarios(&programs.worker, &e, policy.as_deref())?;
    eprintln!(
        "ikq-orchestrator: {} is valid: {} scenarios, {} cells, {} jobs (checked in {:.2} s)",
        experiment.display(),
        e.scenarios.len(),
        e.cells().len(),
        e.jobs("check").len(),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

/// Every half second: the services still up, dead workers restarted (at most
/// `max_restarts` in all); the first failure, when one comes.
async fn supervise(launch: &mut Launch, max_restarts: u32) -> anyhow::Error {
    loop {
        tokio::time::sleep(Duration::from_millis(500)).await;
        if let Err(e) = launch
            .check_services()
            .and_then(|()| launch.revive_workers(max_restarts))
        {
            return e;
        }
    }
}

/// The run's registry and corrector, which take scenes signed with a fresh key of this run
/// (in its private directory, kept for --resume: the corrector takes scenes only from this
/// run's registry, whoever else is on the network, SEC-6), and the rerun bridge where asked (started and subscribed before any
/// worker, so it sees every episode from its start); each waited for until it is alive.
async fn start_services(
    session: &zenoh::Session,
    launch: &mut Launch,
    programs: &Programs,
    p: &Prepared,
    private: &RunState,
    flags: &[String],
    rerun: &RerunArgs,
) -> Result<()> {
    let key_file = private.scene_key();
    if !key_file.exists() {
        ikq_common::scene_auth::SceneKey::write_new(&key_file)?;
    }
    let key_flag = ["--scene-key".to_owned(), key_file.display().to_string()];
    let mut args = vec![
        "--state-file".to_owned(),
        private.registry_state().display().to_string(),
    ];
    args.extend(key_flag.iter().cloned());
    args.extend(flags.iter().cloned());
    launch.start_service("registry", &programs.registry, args)?;
    let mut args = vec!["serve".to_owned()];
    args.extend(key_flag.iter().cloned());
    args.extend(flags.iter().cloned());
    launch.start_service("corrector", &programs.corrector, args)?;
    let startup = Duration::from_secs_f64(p.config.startup_timeout_s);
    wait_alive(session, launch, &["registry", "corrector"], startup).await?;
    let Some(viewer) = rerun.bridge_flags() else {
        return Ok(());
    };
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
    wait_tokens(session, launch, &token, startup).await
}

/// `workers` workers of `run`, named `<run>-w<i>`, with the run's policy and Zenoh flags.
fn start_workers(
    launch: &mut Launch,
    program: &std::path::Path,
    run: &str,
    workers: u32,
    policy: Option<&str>,
    flags: &[String],
) -> Result<()> {
    for i in 1..=workers {
        let mut args = vec![
            "--run".to_owned(),
            run.to_owned(),
            "--worker-id".to_owned(),
            format!("{run}-w{i}"),
        ];
        if let Some(policy) = policy {
            args.extend(["--policy".to_owned(), policy.to_owned()]);
        }
        args.extend(flags.iter().cloned());
        launch.start_worker(&format!("worker-{i}"), program, args)?;
    }
    Ok(())
}

pub async fn run_local(
    c: Common,
    workers: u32,
    worker_cmd: Option<PathBuf>,
    policy: Option<String>,
    rerun: RerunArgs,
) -> Result<ExitCode> {
    let programs = Programs::find(worker_cmd)?;
    if let Some(path) = &c.experiment {
        // Before anything starts or any directory is made: a broken scenario or policy is
        // named now.
        let e = Experiment::load(path)?;
        let policy = the_policy(policy.clone(), &e)?;
        crate::check::check_scenarios(&programs.worker, &e, policy.as_deref())?;
    }
    let mut p = prepare(&c)?;
    let policy = the_policy(policy, &p.experiment)?;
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
    let private = RunState::open(&state_root(c.state_dir.as_deref())?, &p.run, &p.out)?;
    if let Err(e) = start_services(
        &session,
        &mut launch,
        &programs,
        &p,
        &private,
        &flags,
        &rerun,
    )
    .await
    {
        launch.stop(Duration::ZERO).await;
        return Err(e);
    }
    start_workers(
        &mut launch,
        &programs.worker,
        &p.run,
        workers,
        policy.as_deref(),
        &flags,
    )?;
    eprintln!(
        "ikq-orchestrator: run {} — {} episodes on {workers} workers; logs in {}",
        p.run,
        p.table.total(),
        p.out.join("logs").display()
    );
    let max_restarts = p.config.worker_restarts.unwrap_or(2 * workers);
    let grace = Duration::from_secs_f64(p.config.grace_s);
    let run = p.run.clone();
    let served = {
        let serving = serve(
            &session,
            &run,
            &mut p.table,
            &mut p.journal,
            !c.no_progress,
            grace,
            shutdown_signal(),
        );
        tokio::select! {
            r = serving => r,
            e = supervise(&mut launch, max_restarts) => Err(e),
        }
    };
    launch.stop(Duration::from_secs(10)).await;
    let code = ended(&p, served)?;
    if p.table.done() == p.table.total() {
        private.remove()?; // every job counted: nothing left to resume
    }
    Ok(code)
}

/// The run's results once serving ended: the final report, or on an error what was counted
/// (its summary says so), and the error.
fn ended(p: &Prepared, served: Result<End>) -> Result<ExitCode> {
    match served {
        Ok(end) => finish(p, &p.table, end),
        Err(e) => {
            let _ = report::write(
                &p.out,
                &p.experiment,
                p.table.results(),
                p.table.failures(),
                &stats(p, &p.table),
                &provenance(p, &p.table),
            );
            Err(e)
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::jobs::Failure;

    #[test]
    fn failures_are_told_once_per_scenario_and_error_naming_the_file() {
        let dir = std::env::temp_dir().join(format!("ikq-run-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("mine.toml"), "name = \"mine\"\n").unwrap();
        let e = Experiment::parse(
            "name = \"x\"\nepisodes = 3\nmodes = [\"baseline\"]\nscenarios = [\"middle\", \"mine.toml\"]\n",
            &dir,
            &dir.join("x.toml"),
        )
        .unwrap();
        let fail = |job: &str, scenario: &str, error: &str| Failure {
            job_id: job.into(),
            scenario: scenario.into(),
            errors: vec![error.into(); 3],
        };
        let lines = failure_lines(
            &e,
            &[
                fail(
                    "mine--baseline--e0",
                    "mine",
                    "ScenarioError: episode: bogus",
                ),
                fail(
                    "mine--baseline--e1",
                    "mine",
                    "ScenarioError: episode: bogus",
                ),
                fail("middle--baseline--e2", "middle", "worker died"),
            ],
        );
        assert_eq!(lines.len(), 2, "{lines:?}");
        let mine = dir.join("mine.toml").display().to_string();
        assert!(
            lines[0].starts_with(&format!("2 job(s) of scenario mine ({mine})")),
            "{}",
            lines[0]
        );
        assert!(lines[0].ends_with("first error: ScenarioError: episode: bogus"));
        assert!(lines[1].contains("(shipped middle)"), "{}", lines[1]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
