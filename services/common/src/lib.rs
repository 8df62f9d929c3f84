//! What every ikq service shares, transport only: the Zenoh command-line flags and session,
//! TOML config files, `tracing` logs, liveliness tokens, the typed-error reply helpers, scene
//! signatures and durable files. The messages' meaning (their conversion to the corrector
//! library's types) is `ikq-wire`'s.

pub mod durable;
pub mod scene_auth;
pub mod sealed;
pub mod stats;

/// The build these binaries come from (`build.rs`).
pub mod build {
    /// The git revision built from; empty outside a git checkout.
    pub const GIT_REVISION: &str = env!("IKQ_GIT_REVISION");
    /// "true" / "false": tracked files differed from the revision at build time; empty when
    /// unknown.
    pub const GIT_DIRTY: &str = env!("IKQ_GIT_DIRTY");
    /// The zenoh crate's version (Cargo.lock).
    pub const ZENOH_VERSION: &str = env!("IKQ_ZENOH_VERSION");
    /// What `--version` prints after the program's name: `0.1.0 (git 1a2b3c4d5e6f, zenoh 1.10.0)`.
    pub const LONG_VERSION: &str = concat!(
        env!("CARGO_PKG_VERSION"),
        " (git ",
        env!("IKQ_GIT_REVISION_SHORT"),
        ", zenoh ",
        env!("IKQ_ZENOH_VERSION"),
        ")"
    );
}

use std::path::Path;

use anyhow::{Context, Result};
use ikq_proto::Message;
use zenoh::query::Query;
use zenoh::{Session, Wait};

/// The Zenoh flags flattened into every service's command line.
///
/// The default is a peer on loopback with multicast scouting off: processes find each other
/// only through the endpoints given here (the local launcher wires them), never by accident.
/// Across machines, give every process `--mode client --connect tcp/<router>:7447`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh session mode (`-m`, as zenoh's own tools spell it).
    #[arg(short = 'm', long, value_enum, default_value_t = Mode::Peer)]
    pub mode: Mode,
    /// Endpoint to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable; `-e`).
    #[arg(short = 'e', long)]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. `tcp/127.0.0.1:0` (repeatable, `-l`; default: zenoh's for
    /// the mode).
    #[arg(short = 'l', long)]
    pub listen: Vec<String>,
    /// A zenoh JSON5 config file, applied before the flags above (TLS, access control, ...;
    /// `-c`, zenoh's short flag for its config; `--config` is this service's own TOML).
    #[arg(short = 'c', long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// Find peers by UDP multicast (off by default).
    #[arg(long)]
    pub multicast_scouting: bool,
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod zenoh_args_tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        zenoh: ZenohArgs,
    }

    #[test]
    fn zenohs_short_flags_are_aliases_of_the_long_ones() {
        let short = Cli::try_parse_from([
            "x",
            "-m",
            "client",
            "-e",
            "tcp/h:7447",
            "-l",
            "tcp/0.0.0.0:0",
            "-c",
            "z.json5",
        ])
        .unwrap()
        .zenoh;
        let long = Cli::try_parse_from([
            "x",
            "--mode",
            "client",
            "--connect",
            "tcp/h:7447",
            "--listen",
            "tcp/0.0.0.0:0",
            "--zenoh-config",
            "z.json5",
        ])
        .unwrap()
        .zenoh;
        assert_eq!(format!("{short:?}"), format!("{long:?}"));
        assert_eq!(short.mode, Mode::Client);
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    #[default]
    Peer,
    Client,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

impl ZenohArgs {
    /// The zenoh configuration these flags describe.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow::anyhow!("cannot load zenoh config {}: {e}", path.display()))?,
            None => zenoh::Config::default(),
        };
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
        };
        set(&mut config, "mode", format!("{:?}", self.mode.as_str()))?;
        if !self.connect.is_empty() {
            set(
                &mut config,
                "connect/endpoints",
                serde_json::to_string(&self.connect)?,
            )?;
        }
        if !self.listen.is_empty() {
            set(
                &mut config,
                "listen/endpoints",
                serde_json::to_string(&self.listen)?,
            )?;
        }
        if self.zenoh_config.is_none() || self.multicast_scouting {
            set(
                &mut config,
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            )?;
        }
        Ok(config)
    }

    /// Open the session.
    pub async fn open(&self) -> Result<Session> {
        let config = self.config()?;
        zenoh::open(config)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the zenoh session: {e}"))
    }
}

/// Log through `tracing`, filtered by `RUST_LOG` (default `info`), to stderr (no ANSI codes
/// unless stderr is a terminal).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    // Colours only for a person at a terminal; log files get plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Load a TOML config file into a serde struct (which should `deny_unknown_fields`); `None`
/// gives the defaults.
pub fn load_config<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))
}

/// Announce this process on `alive(service, id)` for as long as the token lives.
pub async fn announce(
    session: &Session,
    service: &str,
    id: &str,
) -> Result<zenoh::liveliness::LivelinessToken> {
    let key = ikq_proto::keys::alive(service, id)?;
    session
        .liveliness()
        .declare_token(key)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare liveliness token: {e}"))
}

/// The ids of the live instances of `service` (the last chunk of each `alive(service, id)`
/// token answering within `timeout`), sorted.
pub async fn alive_ids(
    session: &Session,
    service: &str,
    timeout: std::time::Duration,
) -> Result<Vec<String>> {
    let key = ikq_proto::keys::alive_all(service)?;
    let replies = session
        .liveliness()
        .get(&key)
        .timeout(timeout)
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let mut ids = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result()
            && let Some(id) = sample.key_expr().as_str().rsplit('/').next()
        {
            ids.push(id.to_owned());
        }
    }
    ids.sort();
    Ok(ids)
}

/// A process id unique enough for liveliness keys: `<host>-<pid>`.
pub fn instance_id() -> String {
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| ikq_proto::keys::check_chunk("host", h).is_ok())
        .unwrap_or_else(|| "host".to_owned());
    format!("{host}-{}", std::process::id())
}

/// Reply a message to a query on the query's own key. Zenoh sends a reply at once (its
/// `.await` is a ready future), so this never blocks: any thread may call it, a solver
/// thread included.
pub fn reply_ok(query: &Query, message: &impl Message) {
    let key = query.key_expr().clone();
    if let Err(e) = query.reply(key, message.encode_to_vec()).wait() {
        tracing::warn!("cannot send reply: {e}");
    }
}

/// Reply a typed error (as [`reply_ok`], from any thread).
pub fn reply_err(query: &Query, error: &ikq_proto::Error) {
    tracing::debug!(key = %query.key_expr(), %error, "error reply");
    if let Err(e) = query.reply_err(error.encode_to_vec()).wait() {
        tracing::warn!("cannot send error reply: {e}");
    }
}

/// The query's payload bytes (empty when it has none).
pub fn payload(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

/// The query's payload bytes, refused (`INVALID_ARGUMENT`, field `payload`) above `max_bytes`.
pub fn bounded_payload(query: &Query, max_bytes: usize) -> Result<Vec<u8>, ikq_proto::Error> {
    let len = query.payload().map_or(0, zenoh::bytes::ZBytes::len);
    if len > max_bytes {
        return Err(ikq_proto::Error::invalid(
            "payload",
            format!("{len} bytes is more than the {max_bytes} this query takes"),
        ));
    }
    Ok(payload(query))
}

/// Reply a handler's result: the message, or the typed error.
pub fn respond<M: Message>(query: &Query, result: &Result<M, ikq_proto::Error>) {
    match result {
        Ok(message) => reply_ok(query, message),
        Err(e) => reply_err(query, e),
    }
}

/// Answer a query with a plain handler: the payload (refused above `max_bytes`) goes to
/// `handle`, its result back as the reply. Returns the handler's error, for logging.
pub fn answer<M: Message>(
    query: &Query,
    max_bytes: usize,
    handle: impl FnOnce(&[u8]) -> Result<M, ikq_proto::Error>,
) -> Option<ikq_proto::Error> {
    let result = bounded_payload(query, max_bytes).and_then(|bytes| handle(&bytes));
    respond(query, &result);
    result.err()
}

/// Wait for Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}
