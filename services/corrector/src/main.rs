//! `ikq-corrector`: the iKinQP corrector on the command line, and as the Zenoh service.

use std::io::{BufRead, Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use ikinqp::{AnyCorrector, Corrector, with_corrector};
use ikq_common::stats::percentile;
use ikq_corrector::serve::ServeConfig;
use ikq_corrector::{
    MAX_WORK_UNITS, SolveReply, check_work, fk_document, params_document, parse_joint_list,
    parse_request,
};

#[derive(Parser)]
#[command(
    name = "ikq-corrector",
    version = ikq_common::build::LONG_VERSION,
    about = "iKinQP safety corrector: correct a proposed joint target, or print forward kinematics"
)]
struct Cli {
    /// The robot: a shipped model's name (kinova3, the default, or panda) or a model directory
    /// (one *.urdf, one *.srdf and one *.scene.json, as ikq-export-model writes them). `serve`
    /// takes it more than once and serves every shipped model by default; a request names its
    /// robot (the first when it names none).
    #[arg(long, global = true, value_name = "NAME|DIR")]
    model: Vec<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Read one JSON request (stdin by default) and write the JSON reply to stdout.
    ///
    /// Exit code 0 when solved (ok, truncated or failsafe), 2 when the request is rejected.
    Solve {
        /// Request file; `-` or absent reads stdin.
        #[arg(long)]
        request: Option<PathBuf>,
        /// Solve the same request N times and print the latency distribution (µs) on stderr.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=10_000_000))]
        repeat: u32,
        /// Stream mode: one JSON request per input line, one JSON reply per output line
        /// (flushed), until end of input. A bad line gets a `rejected` reply; the stream goes on.
        #[arg(long, conflicts_with_all = ["repeat"])]
        lines: bool,
    },
    /// Serve corrections over Zenoh on ikq/v1/corrector/correct (CorrectionRequest ->
    /// CorrectionReply), reading each world's obstacles from the registry.
    Serve {
        /// Config file (TOML): `registry_timeout_s`, `metrics_interval_s`, `solve_threads`,
        /// `queue_capacity`, `max_in_flight`, `deadline_s`, `max_work_units`, `watchdog_s`,
        /// `cache_max_worlds`, `cache_idle_s` (see docs/limits.md).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// How long to wait for the registry on a scene-cache miss (overrides the config).
        #[arg(long)]
        registry_timeout_s: Option<f64>,
        /// Use only scenes signed with the key in this file (the registry's `--scene-key`).
        #[arg(long, value_name = "FILE")]
        scene_key: Option<PathBuf>,
        #[command(flatten)]
        zenoh: ikq_common::ZenohArgs,
    },
    /// Print this robot's parameter defaults and every parameter's allowed range (JSON): what a
    /// request may set and what it gets when it sets nothing.
    Params {
        /// Print the `ikq.v1.CorrectorParams` message generated from the same list instead
        /// (proto/ikq/v1/params.proto is this output).
        #[arg(long)]
        proto: bool,
    },
    /// Print the world pose of every link and collision shape at a configuration.
    Fk {
        /// One angle per joint in radians, comma-separated.
        #[arg(long, allow_hyphen_values = true)]
        q_rad: String,
    },
}

fn reject(error: impl Into<String>) -> ExitCode {
    print_json(&SolveReply::rejected(error));
    ExitCode::from(2)
}

fn print_json(v: &impl serde::Serialize) {
    match serde_json::to_string(v) {
        Ok(s) => println!("{s}"),
        Err(e) => eprintln!("ikq-corrector: cannot encode reply: {e}"),
    }
}

fn read_input(path: Option<PathBuf>) -> Result<String, String> {
    let mut text = String::new();
    match path {
        Some(p) if p.as_os_str() != "-" => {
            text = std::fs::read_to_string(&p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?
        }
        _ => {
            std::io::stdin()
                .read_to_string(&mut text)
                .map_err(|e| format!("cannot read stdin: {e}"))?;
        }
    }
    Ok(text)
}

fn solve<const N: usize>(
    corrector: &Corrector<N>,
    request: Option<PathBuf>,
    repeat: u32,
) -> ExitCode {
    let text = match read_input(request) {
        Ok(t) => t,
        Err(e) => return reject(e),
    };
    let req = match parse_request(corrector, &text).and_then(|r| checked(corrector, r)) {
        Ok(r) => r,
        Err(e) => return reject(e),
    };
    let mut samples_us = Vec::with_capacity(repeat as usize);
    let mut last = None;
    for _ in 0..repeat {
        let t0 = Instant::now();
        let result = guarded_correct(corrector, &req);
        samples_us.push(t0.elapsed().as_secs_f64() * 1e6);
        last = Some(result);
    }
    let Some(result) = last else {
        return reject("nothing solved");
    };
    let reply = match result {
        Ok(c) => SolveReply::from_correction(c, samples_us[samples_us.len() - 1]),
        Err(e) => return reject(e),
    };
    if repeat > 1 {
        samples_us.sort_by(f64::total_cmp);
        eprintln!(
            "ikq-corrector: {repeat} solves, latency us: p50 {:.1} p90 {:.1} p99 {:.1} max {:.1}",
            percentile(&samples_us, 50.0),
            percentile(&samples_us, 90.0),
            percentile(&samples_us, 99.0),
            samples_us[samples_us.len() - 1]
        );
    }
    print_json(&reply);
    ExitCode::SUCCESS
}

/// The work budget (SEC-3), as for the service.
fn checked<const N: usize>(
    corrector: &Corrector<N>,
    req: ikinqp::Request<N>,
) -> Result<ikinqp::Request<N>, String> {
    check_work(corrector, &req, MAX_WORK_UNITS)
        .map(|_| req)
        .map_err(|(field, why)| format!("invalid {field}: {why}"))
}

/// A correction; a panic becomes a rejection (SAFE-7).
fn guarded_correct<const N: usize>(
    corrector: &Corrector<N>,
    req: &ikinqp::Request<N>,
) -> Result<ikinqp::Correction, String> {
    ikq_corrector::pool::guarded(|| {
        corrector
            .correct(req)
            .map_err(ikq_corrector::pool::from_lib)
    })
    .map_err(|e| e.to_string())
}

fn solve_one<const N: usize>(corrector: &Corrector<N>, line: &str) -> SolveReply {
    let req = match parse_request(corrector, line).and_then(|r| checked(corrector, r)) {
        Ok(r) => r,
        Err(e) => return SolveReply::rejected(e),
    };
    let t0 = Instant::now();
    let result = guarded_correct(corrector, &req);
    let us = t0.elapsed().as_secs_f64() * 1e6;
    match result {
        Ok(c) => SolveReply::from_correction(c, us),
        Err(e) => SolveReply::rejected(e),
    }
}

fn stream<const N: usize>(corrector: &Corrector<N>, request: Option<PathBuf>) -> ExitCode {
    let input: Box<dyn BufRead> = match request {
        Some(p) if p.as_os_str() != "-" => match std::fs::File::open(&p) {
            Ok(f) => Box::new(std::io::BufReader::new(f)),
            Err(e) => return reject(format!("cannot read {}: {e}", p.display())),
        },
        _ => Box::new(std::io::stdin().lock()),
    };
    let mut out = std::io::stdout().lock();
    for line in input.lines() {
        let Ok(line) = line else { break };
        if line.trim().is_empty() {
            continue;
        }
        let reply = solve_one(corrector, &line);
        let text = serde_json::to_string(&reply)
            .unwrap_or_else(|e| format!("{{\"status\":\"rejected\",\"error\":\"encode: {e}\"}}"));
        if writeln!(out, "{text}").and_then(|()| out.flush()).is_err() {
            break; // the reader went away
        }
    }
    ExitCode::SUCCESS
}

fn fk<const N: usize>(corrector: &Corrector<N>, q_rad: &str) -> ExitCode {
    let q = match parse_joint_list(q_rad) {
        Ok(q) => q,
        Err(e) => {
            eprintln!("ikq-corrector fk: {e}");
            return ExitCode::from(2);
        }
    };
    print_json(&fk_document(corrector, &q));
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let serving = matches!(cli.command, Command::Serve { .. });
    let specs: Vec<String> = match (cli.model.is_empty(), serving) {
        (true, true) => ikinqp::model::shipped_names()
            .into_iter()
            .map(str::to_owned)
            .collect(),
        (true, false) => vec![ikinqp::model::shipped_names()[0].to_owned()],
        (false, _) => cli.model.clone(),
    };
    if !serving && specs.len() > 1 {
        eprintln!("ikq-corrector: --model: only `serve` takes more than one");
        return ExitCode::from(2);
    }
    let mut robots = Vec::new();
    for spec in &specs {
        match AnyCorrector::load(spec) {
            Ok(c) => robots.push((robot_name(spec), c)),
            Err(e) => {
                eprintln!("ikq-corrector: --model {spec}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let corrector = robots[0].1.clone();
    match cli.command {
        Command::Solve {
            request,
            lines: true,
            ..
        } => with_corrector!(&corrector, c => stream(c, request)),
        Command::Solve {
            request, repeat, ..
        } => with_corrector!(&corrector, c => solve(c, request, repeat)),
        Command::Fk { q_rad } => with_corrector!(&corrector, c => fk(c, &q_rad)),
        Command::Params { proto: true } => {
            print!("{}", ikinqp::params::proto_message());
            ExitCode::SUCCESS
        }
        Command::Params { proto: false } => {
            print_json(&with_corrector!(&corrector, c => params_document(c)));
            ExitCode::SUCCESS
        }
        Command::Serve {
            config,
            registry_timeout_s,
            scene_key,
            zenoh,
        } => match serve(robots, config, registry_timeout_s, scene_key, zenoh) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                tracing::error!("{e:#}");
                eprintln!("ikq-corrector serve: {e:#}");
                ExitCode::FAILURE
            }
        },
    }
}

/// The name a request uses for the robot of `--model spec`: a shipped model's name, or a model
/// directory's last component.
fn robot_name(spec: &str) -> String {
    std::path::Path::new(spec)
        .file_name()
        .map_or_else(|| spec.to_owned(), |n| n.to_string_lossy().into_owned())
}

fn serve(
    robots: ikq_corrector::serve::Robots,
    config: Option<PathBuf>,
    registry_timeout_s: Option<f64>,
    scene_key: Option<PathBuf>,
    zenoh: ikq_common::ZenohArgs,
) -> anyhow::Result<()> {
    ikq_common::init_logging();
    let mut config: ServeConfig = ikq_common::load_config(config.as_deref())?;
    if let Some(t) = registry_timeout_s {
        config.registry_timeout_s = t;
    }
    config.validate()?;
    let key = scene_key
        .as_deref()
        .map(ikq_common::scene_auth::SceneKey::load)
        .transpose()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let served = runtime.block_on(async {
        let session = zenoh.open().await?;
        ikq_corrector::serve::serve(session, robots, config, key, ikq_common::shutdown_signal())
            .await
    });
    // SIGTERM stops the process within a second whatever a solver thread is doing: the solver
    // threads are not the runtime's and end with the process.
    runtime.shutdown_timeout(std::time::Duration::from_millis(500));
    served
}
