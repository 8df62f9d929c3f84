//! `ikq-orchestrator run`: the whole system on one machine. Starts the registry, the corrector
//! and K workers as child processes wired to this process over loopback (Zenoh peer mode), or
//! to the router the user names, waits for the services' liveliness tokens, restarts workers
//! that die while jobs remain, and stops everything at the end. Each child logs to
//! `<out>/logs/<name>.log`.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ikq_common::ZenohArgs;
use tokio::process::{Child, Command};

/// Where the other programs are.
#[derive(Debug, Clone)]
pub struct Programs {
    pub registry: PathBuf,
    pub corrector: PathBuf,
    pub worker: PathBuf,
    /// The rerun bridge (`ikq-rerun`), started only when a run is watched or recorded.
    pub rerun: PathBuf,
}

/// `env`'s value if set, else `rel` in the current directory or above `exe`, else `name` on
/// `PATH`.
fn python_program(env: &str, rel: &str, name: &str, exe: &Path) -> PathBuf {
    if let Some(p) = std::env::var_os(env) {
        return PathBuf::from(p);
    }
    let mut candidates = vec![PathBuf::from(rel)];
    candidates.extend(exe.ancestors().map(|a| a.join(rel)));
    candidates
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from(name))
}

impl Programs {
    /// The registry and corrector beside this binary; the worker from `IKQ_WORKER_BIN`, else
    /// `.venv/bin/ikq-worker` in the current directory or above this binary, else `PATH`; the
    /// rerun bridge likewise from `IKQ_RERUN_BIN` or `.venv-viz/bin/ikq-rerun`.
    pub fn find(worker: Option<PathBuf>) -> Result<Self> {
        let exe = std::env::current_exe().context("cannot locate this binary")?;
        let dir = exe.parent().unwrap_or(Path::new("."));
        let sibling = |name: &str| -> Result<PathBuf> {
            let p = dir.join(name);
            if p.is_file() {
                Ok(p)
            } else {
                bail!(
                    "{name} not found beside {} (build the workspace: cargo build)",
                    exe.display()
                )
            }
        };
        let worker = worker.unwrap_or_else(|| {
            python_program("IKQ_WORKER_BIN", ".venv/bin/ikq-worker", "ikq-worker", &exe)
        });
        Ok(Self {
            registry: sibling("ikq-registry")?,
            corrector: sibling("ikq-corrector")?,
            worker,
            rerun: python_program(
                "IKQ_RERUN_BIN",
                ".venv-viz/bin/ikq-rerun",
                "ikq-rerun",
                &exe,
            ),
        })
    }
}

/// The Zenoh flags children get: loopback wiring to `hub` (this process) by default; with the
/// user's flags, the same connections (and, when this process is the router, its listen
/// endpoints), joining as clients of a router, or as peers.
pub fn child_zenoh_flags(user: &ZenohArgs, hub: Option<&str>) -> Vec<String> {
    let mut flags = Vec::new();
    let mut connect: Vec<String> = user.connect.clone();
    let mode = match (hub, user.mode) {
        (Some(endpoint), _) => {
            connect = vec![endpoint.to_owned()];
            flags.extend(["--listen".into(), "tcp/127.0.0.1:0".into()]);
            "peer"
        }
        (None, ikq_common::Mode::Peer) => "peer",
        (None, ikq_common::Mode::Client) => "client",
        (None, ikq_common::Mode::Router) => {
            // Reach this router where it listens (0.0.0.0 / [::] mean "here").
            connect.extend(user.listen.iter().map(|l| {
                l.replace("0.0.0.0", "127.0.0.1")
                    .replace("[::]", "127.0.0.1")
            }));
            "client"
        }
    };
    flags.extend(["--mode".into(), mode.into()]);
    for c in connect {
        flags.extend(["--connect".into(), c]);
    }
    if hub.is_none() {
        if let Some(cfg) = &user.zenoh_config {
            flags.extend(["--zenoh-config".into(), cfg.display().to_string()]);
        }
        if user.multicast_scouting {
            flags.push("--multicast-scouting".into());
        }
    }
    flags
}

/// A free loopback port for this process to listen on.
pub fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("no free loopback port")?;
    Ok(l.local_addr()?.port())
}

struct Proc {
    name: String,
    program: PathBuf,
    args: Vec<String>,
    child: Child,
}

/// The children of a local run.
pub struct Launch {
    logs: PathBuf,
    services: Vec<Proc>,
    workers: Vec<Proc>,
    pub worker_restarts: u32,
}

fn spawn(logs: &Path, name: &str, program: &Path, args: &[String]) -> Result<Proc> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(logs.join(format!("{name}.log")))?;
    let child = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("cannot start {name} ({})", program.display()))?;
    tracing::info!(name, pid = child.id(), "started");
    Ok(Proc {
        name: name.to_owned(),
        program: program.to_owned(),
        args: args.to_vec(),
        child,
    })
}

async fn terminate(p: &mut Proc, wait: Duration) {
    if let Ok(Some(_)) = p.child.try_wait() {
        return;
    }
    if let Some(pid) = p.child.id() {
        // SIGTERM first, so services log their final metrics.
        let _ = Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status()
            .await;
    }
    if tokio::time::timeout(wait, p.child.wait()).await.is_err() {
        let _ = p.child.kill().await;
    }
}

impl Launch {
    pub fn new(logs: PathBuf) -> Result<Self> {
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("cannot create {}", logs.display()))?;
        Ok(Self {
            logs,
            services: Vec::new(),
            workers: Vec::new(),
            worker_restarts: 0,
        })
    }

    pub fn start_service(&mut self, name: &str, program: &Path, args: Vec<String>) -> Result<()> {
        let p = spawn(&self.logs, name, program, &args)?;
        self.services.push(p);
        Ok(())
    }

    pub fn start_worker(&mut self, name: &str, program: &Path, args: Vec<String>) -> Result<()> {
        let p = spawn(&self.logs, name, program, &args)?;
        self.workers.push(p);
        Ok(())
    }

    /// A service that exited early is an error (its log says why).
    pub fn check_services(&mut self) -> Result<()> {
        for p in &mut self.services {
            if let Ok(Some(status)) = p.child.try_wait() {
                bail!(
                    "{} exited ({status}); see {}",
                    p.name,
                    self.logs.join(format!("{}.log", p.name)).display()
                );
            }
        }
        Ok(())
    }

    /// Restart workers that died (exited unsuccessfully or were killed), up to `max_restarts`
    /// in all. A worker that exits successfully was told the run is finished.
    pub fn revive_workers(&mut self, max_restarts: u32) -> Result<()> {
        let mut crashed = false;
        for p in &mut self.workers {
            let Ok(Some(status)) = p.child.try_wait() else {
                continue;
            };
            if status.success() {
                continue;
            }
            crashed = true;
            if self.worker_restarts >= max_restarts {
                continue;
            }
            self.worker_restarts += 1;
            tracing::warn!(worker = p.name, %status, "worker exited before the end: restarting");
            *p = spawn(&self.logs, &p.name, &p.program, &p.args)?;
        }
        let all_gone = self
            .workers
            .iter_mut()
            .all(|p| matches!(p.child.try_wait(), Ok(Some(_))));
        if crashed && all_gone {
            bail!(
                "every worker exited and {} restarts are used up; see {}",
                self.worker_restarts,
                self.logs.display()
            );
        }
        Ok(())
    }

    /// Let workers exit by themselves (they were told the run is finished), then stop all.
    pub async fn stop(mut self, worker_grace: Duration) {
        let deadline = Instant::now() + worker_grace;
        for p in &mut self.workers {
            let left = deadline.saturating_duration_since(Instant::now());
            terminate(p, left.max(Duration::from_millis(100))).await;
        }
        for p in self.services.iter_mut().rev() {
            terminate(p, Duration::from_secs(3)).await;
        }
    }
}

/// Wait until a live instance of each service is announced.
pub async fn wait_alive(
    session: &zenoh::Session,
    launch: &mut Launch,
    services: &[&str],
    timeout: Duration,
) -> Result<()> {
    let keys = services
        .iter()
        .map(|s| Ok((*s, ikq_proto::keys::alive_all(s)?)))
        .collect::<Result<Vec<_>>>()?;
    wait_tokens(session, launch, &keys, timeout).await
}

/// Wait until each `(service, liveliness key expression)` has a token.
pub async fn wait_tokens(
    session: &zenoh::Session,
    launch: &mut Launch,
    tokens: &[(&str, String)],
    timeout: Duration,
) -> Result<()> {
    let t0 = Instant::now();
    for (service, key) in tokens {
        loop {
            let replies = session
                .liveliness()
                .get(key)
                .timeout(Duration::from_millis(500))
                .await
                .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
            if replies.recv_async().await.is_ok() {
                tracing::info!(service, "is up");
                break;
            }
            launch.check_services()?;
            if t0.elapsed() > timeout {
                bail!("{service} did not come up within {} s", timeout.as_secs());
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    Ok(())
}
