//! `ikq-loadgen`: simulated evaluation workers against running services (registry and one or
//! more `ikq-corrector serve`), stepped up until the corrections saturate; prints the capacity
//! table and writes it as JSON. The request mix is `ikq_loadgen::Mix` (see the library).
//! `scripts/capacity.sh` starts the services on loopback and runs it.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use ikq_common::{ZenohArgs, init_logging};
use ikq_loadgen::{Mix, Outcome, StepReport, Tally, report, saturated};
use ikq_proto::{
    CorrectionReply, CorrectionRequest, EpisodeResult, JobResult, LeaseReply, LeaseRequest,
    Message, Obstacle, ResultAck, Scene, SceneUpdate, TraceSample, keys, lease_reply,
};
use zenoh::Session;
use zenoh::query::{ConsolidationMode, QueryTarget};

#[derive(Parser)]
#[command(name = "ikq-loadgen", version = ikq_common::build::LONG_VERSION, about)]
struct Cli {
    /// Simulated workers per step, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16,32,64")]
    workers: Vec<usize>,
    /// Seconds per step.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Simulator wall time between two corrections (s): 2 points x 0.01 s measured.
    #[arg(long, default_value_t = 0.02)]
    sim_s_per_correction: f64,
    /// Simulator steps per correction (a trace sample each).
    #[arg(long, default_value_t = 2)]
    steps_per_correction: u32,
    /// Simulator steps per episode (a scene publication each).
    #[arg(long, default_value_t = 200)]
    steps_per_episode: u32,
    /// A correction not answered in this time is a timeout (the worker's default).
    #[arg(long, default_value_t = 0.5)]
    timeout_s: f64,
    /// Stop stepping up after the first saturated step.
    #[arg(long)]
    stop_when_saturated: bool,
    /// Load the orchestrator serving this run instead of the correctors
    /// (`ikq-orchestrator serve --run RUN` of an experiment with enough episodes): simulated
    /// workers lease a job and report a minimal valid result back to back, stepped as
    /// `--workers`.
    #[arg(long, value_name = "RUN")]
    orchestrator_run: Option<String>,
    /// Write the table as JSON here.
    #[arg(long, value_name = "FILE")]
    out: Option<std::path::PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// The scenarios' start pose.
const START_Q: [f64; 7] = [
    0.55,
    0.3,
    0.0,
    1.8,
    0.0,
    1.042,
    -std::f64::consts::FRAC_PI_2,
];

fn red_block() -> Obstacle {
    Obstacle {
        id: "red".into(),
        center_m: vec![-0.225, 0.0, 0.9],
        half_extents_m: vec![0.05, 0.06, 0.1],
        quat_wxyz: vec![1.0, 0.0, 0.0, 0.0],
        ..Obstacle::default()
    }
}

/// The live instances of `service` (their liveliness ids).
async fn alive(session: &Session, service: &str) -> Result<Vec<String>> {
    ikq_common::alive_ids(session, service, Duration::from_millis(500)).await
}

/// One query, timed: the first reply's payload, or how it failed.
async fn ask(
    session: &Session,
    selector: &str,
    payload: Vec<u8>,
    spread: bool,
    timeout: Duration,
) -> (Outcome, Vec<u8>) {
    let t0 = Instant::now();
    let mut get = session.get(selector).payload(payload).timeout(timeout);
    if spread {
        get = get
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None);
    }
    let Ok(replies) = get.await else {
        return (Outcome::TimedOut, Vec::new());
    };
    match replies.recv_async().await {
        Ok(reply) => match reply.result() {
            Ok(sample) => (
                Outcome::Answered(t0.elapsed().as_secs_f64()),
                sample.payload().to_bytes().into_owned(),
            ),
            Err(e) => {
                let code = ikq_proto::Error::decode(&*e.payload().to_bytes()).map_or(0, |e| e.code);
                (Outcome::Refused(code), Vec::new())
            }
        },
        Err(_) => (Outcome::TimedOut, Vec::new()),
    }
}

/// One simulated worker until `until`.
async fn worker(
    session: Session,
    index: usize,
    step: usize,
    replicas: Vec<String>,
    mix: Mix,
    phase: f64,
    until: Instant,
) -> Result<Tally> {
    let world = format!("loadgen-{step}-{index}");
    let job = format!("load--ikinqp-rl--n2--e{index}");
    let publisher = session
        .declare_publisher(keys::trace_from("loadgen", &job, &world)?)
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let timeout = Duration::from_secs_f64(mix.timeout_s);
    let update = SceneUpdate {
        replace: true,
        remove_ids: vec![],
        upsert: vec![red_block()],
    }
    .encode_to_vec();
    let mut tally = Tally::default();
    let mut version = 0;
    let mut step_in_episode = mix.steps_per_episode;
    let mut turn = index;
    // Real workers are not in step: start this one `phase` of a correction's period late.
    tokio::time::sleep(Duration::from_secs_f64(phase * mix.sim_s_per_correction)).await;
    while Instant::now() < until {
        if step_in_episode >= mix.steps_per_episode {
            let (outcome, bytes) = ask(
                &session,
                &keys::scene_update(&world)?,
                update.clone(),
                false,
                timeout,
            )
            .await;
            tally.scene_updates.push(outcome);
            if let Ok(scene) = Scene::decode(bytes.as_slice()) {
                version = scene.version;
            }
            step_in_episode = 0;
        }
        tokio::time::sleep(Duration::from_secs_f64(mix.sim_s_per_correction)).await;
        for k in 0..mix.steps_per_correction {
            let sample = TraceSample {
                run: "loadgen".into(),
                job_id: job.clone(),
                step: step_in_episode + k,
                ..Default::default()
            };
            let _ = publisher.put(sample.encode_to_vec()).await;
            tally.traces += 1;
        }
        step_in_episode += mix.steps_per_correction;
        let wiggle = 0.05 * ((step_in_episode as f64) * 0.1).sin();
        let request = CorrectionRequest {
            world: world.clone(),
            scene_version: version,
            q0_rad: START_Q.to_vec(),
            qd0_rad_s: vec![0.0; 7],
            q1_rad: START_Q.iter().map(|q| q + 0.1 + wiggle).collect(),
            ..Default::default()
        };
        let (selector, spread) = if replicas.is_empty() {
            (keys::correct(), false)
        } else {
            turn = (turn + 1) % replicas.len();
            (keys::correct_at(&replicas[turn])?, true)
        };
        let (outcome, bytes) = ask(
            &session,
            &selector,
            request.encode_to_vec(),
            spread,
            timeout,
        )
        .await;
        let outcome = match outcome {
            Outcome::Answered(_) if CorrectionReply::decode(bytes.as_slice()).is_err() => {
                Outcome::Refused(0)
            }
            o => o,
        };
        tally.corrections.push(outcome);
    }
    Ok(tally)
}

/// One simulated worker leasing and reporting back to back until `until`: the time of each
/// lease-and-result cycle, or how it failed.
async fn lease_cycles(
    session: Session,
    run: String,
    index: usize,
    until: Instant,
) -> Result<Vec<Outcome>> {
    let worker_id = format!("loadgen-{index}");
    let timeout = Duration::from_secs(2);
    let lease_key = keys::job_lease(&run, &worker_id)?;
    let result_key = keys::job_result(&run, &worker_id)?;
    let ask_lease = LeaseRequest {
        worker_id: worker_id.clone(),
    }
    .encode_to_vec();
    let mut out = Vec::new();
    while Instant::now() < until {
        let t0 = Instant::now();
        let (outcome, bytes) = ask(&session, &lease_key, ask_lease.clone(), false, timeout).await;
        let lease = match (
            outcome,
            LeaseReply::decode(bytes.as_slice()).map(|r| r.outcome),
        ) {
            (Outcome::Answered(_), Ok(Some(lease_reply::Outcome::Lease(l)))) => l,
            (Outcome::Answered(_), _) => {
                out.push(Outcome::Refused(0)); // no job left: the experiment is too small
                break;
            }
            (o, _) => {
                out.push(o);
                continue;
            }
        };
        let Some(job) = lease.job else { continue };
        let result = JobResult {
            lease_id: lease.lease_id,
            job_id: job.job_id,
            worker_id: worker_id.clone(),
            episode: Some(EpisodeResult {
                episode: job.episode,
                seed: job.seed,
                steps: 10,
                min_distance_m: 0.05,
                ..Default::default()
            }),
            ..Default::default()
        };
        let (outcome, bytes) = ask(
            &session,
            &result_key,
            result.encode_to_vec(),
            false,
            timeout,
        )
        .await;
        let accepted = ResultAck::decode(bytes.as_slice()).is_ok_and(|a| a.accepted);
        out.push(match outcome {
            Outcome::Answered(_) if accepted => Outcome::Answered(t0.elapsed().as_secs_f64()),
            Outcome::Answered(_) => Outcome::Refused(0),
            o => o,
        });
    }
    Ok(out)
}

/// `workers` simulated workers leasing and reporting back to back for `seconds` (the report's
/// "corrections" are lease-and-result cycles here).
async fn orchestrator_step(
    session: &Session,
    run: &str,
    workers: usize,
    seconds: f64,
) -> Result<StepReport> {
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let tasks: Vec<_> = (0..workers)
        .map(|i| tokio::spawn(lease_cycles(session.clone(), run.to_owned(), i, until)))
        .collect();
    let mut tally = Tally::default();
    for t in tasks {
        tally
            .corrections
            .extend(t.await.context("a simulated worker panicked")??);
    }
    Ok(report(workers, seconds, &tally))
}

async fn step(
    session: &Session,
    workers: usize,
    index: usize,
    mix: Mix,
    seconds: f64,
) -> Result<StepReport> {
    let replicas = alive(session, "corrector").await?;
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let tasks: Vec<_> = (0..workers)
        .map(|i| {
            let phase = i as f64 / workers as f64;
            tokio::spawn(worker(
                session.clone(),
                i,
                index,
                replicas.clone(),
                mix,
                phase,
                until,
            ))
        })
        .collect();
    let mut tally = Tally::default();
    for t in tasks {
        tally.merge(t.await.context("a simulated worker panicked")??);
    }
    Ok(report(workers, seconds, &tally))
}

/// The request mix the flags ask for, each flag inside its range.
fn mix_of(cli: &Cli) -> Result<Mix> {
    if cli.workers.is_empty() || cli.workers.contains(&0) {
        bail!("--workers: give counts > 0, e.g. 1,2,4");
    }
    for (flag, value, least, range) in [
        ("--seconds", cli.seconds, f64::MIN_POSITIVE, "(0, 3600]"),
        ("--timeout-s", cli.timeout_s, f64::MIN_POSITIVE, "(0, 3600]"),
        (
            "--sim-s-per-correction",
            cli.sim_s_per_correction,
            0.0,
            "[0, 3600]",
        ),
    ] {
        if !(value.is_finite() && value >= least && value <= 3600.0) {
            bail!("{flag} must be a number of seconds in {range}, got {value}");
        }
    }
    if cli.steps_per_correction == 0 || cli.steps_per_episode == 0 {
        bail!("--steps-per-correction and --steps-per-episode must be > 0");
    }
    Ok(Mix {
        sim_s_per_correction: cli.sim_s_per_correction,
        steps_per_correction: cli.steps_per_correction,
        steps_per_episode: cli.steps_per_episode,
        timeout_s: cli.timeout_s,
    })
}

async fn run(cli: Cli) -> Result<ExitCode> {
    let mix = mix_of(&cli)?;
    let session = cli.zenoh.open().await?;
    // The session may still be connecting: wait a while for the services' tokens.
    let patience = Instant::now() + Duration::from_secs(10);
    for service in ["registry", "corrector"] {
        while alive(&session, service).await?.is_empty() {
            if Instant::now() > patience {
                bail!("no {service} is alive on this network after 10 s");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    let replicas = alive(&session, "corrector").await?.len();
    eprintln!(
        "ikq-loadgen: {replicas} corrector replica(s); {} s per step",
        cli.seconds
    );
    let (rows, orchestrator_rows) = match &cli.orchestrator_run {
        None => (corrector_steps(&session, &cli, mix).await?, Vec::new()),
        Some(run) => (Vec::new(), orchestrator_steps(&session, &cli, run).await?),
    };
    if let Some(path) = &cli.out {
        let doc = serde_json::json!({
            "orchestrator_steps": orchestrator_rows,
            "replicas": replicas,
            "seconds_per_step": cli.seconds,
            "mix": {
                "sim_s_per_correction": mix.sim_s_per_correction,
                "steps_per_correction": mix.steps_per_correction,
                "steps_per_episode": mix.steps_per_episode,
                "timeout_s": mix.timeout_s,
            },
            "steps": rows.iter().map(|(r, s)| serde_json::json!({"report": r, "saturated": s})).collect::<Vec<_>>(),
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    Ok(ExitCode::SUCCESS)
}

/// The corrector under each `--workers` count in turn, a table row each; a row is saturated
/// when its per-worker rate fell below 90 % of the first's (`--stop-when-saturated` ends there).
async fn corrector_steps(
    session: &zenoh::Session,
    cli: &Cli,
    mix: Mix,
) -> Result<Vec<(StepReport, bool)>> {
    println!(
        "| simulated workers | corrections/s | per worker | p50 / p99 (ms) | timeouts | \
         refused (by code) | scene updates/s | traces/s | saturated |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    let mut rows: Vec<(StepReport, bool)> = Vec::new();
    for (i, &n) in cli.workers.iter().enumerate() {
        let r = step(session, n, i, mix, cli.seconds).await?;
        let sat = rows
            .first()
            .is_some_and(|(alone, _)| saturated(alone, &r, 0.9));
        println!(
            "| {} | {:.0} | {:.1} | {:.2} / {:.2} | {} | {} {:?} | {:.1} | {:.0} | {} |",
            r.workers,
            r.corrections_per_s,
            r.corrections_per_worker_per_s,
            r.correction_p50_ms,
            r.correction_p99_ms,
            r.correction_timeouts,
            r.correction_refusals,
            r.refused_by_code,
            r.scene_updates_per_s,
            r.traces_per_s,
            if sat { "yes" } else { "no" }
        );
        rows.push((r, sat));
        if sat && cli.stop_when_saturated {
            break;
        }
    }
    Ok(rows)
}

/// The orchestrator of run `run` under each `--workers` count of back-to-back lease + result
/// cycles, a table row each.
async fn orchestrator_steps(
    session: &zenoh::Session,
    cli: &Cli,
    run: &str,
) -> Result<Vec<StepReport>> {
    println!(
        "\n| simulated workers, back to back | lease + result cycles/s | p50 / p99 (ms) | failed |"
    );
    println!("|---:|---:|---:|---:|");
    let mut rows = Vec::new();
    for &n in &cli.workers {
        let r = orchestrator_step(session, run, n, cli.seconds).await?;
        println!(
            "| {} | {:.0} | {:.2} / {:.2} | {} |",
            r.workers,
            r.corrections_per_s,
            r.correction_p50_ms,
            r.correction_p99_ms,
            r.correction_timeouts + r.correction_refusals
        );
        rows.push(r);
    }
    Ok(rows)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> ExitCode {
    init_logging();
    match run(Cli::parse()).await {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ikq-loadgen: {e:#}");
            ExitCode::FAILURE
        }
    }
}
