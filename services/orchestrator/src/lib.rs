//! The episode orchestrator: experiment files expanded into episode jobs ([`experiment`]),
//! leased to workers and counted exactly once ([`jobs`]) once they pass [`result_check`], journaled so a run survives the
//! orchestrator's death ([`journal`]), served over Zenoh ([`serve`]),
//! summarised like the paper's Table I ([`report`]); [`run`] is one run of an experiment and
//! [`launch`] the processes a local run starts.

pub mod check;
pub mod experiment;
pub mod jobs;
pub mod journal;
pub mod launch;
pub mod private;
pub mod provenance;
pub mod report;
pub mod result_check;
pub mod run;
pub mod serve;

use serde::Deserialize;

/// The orchestrator's config file (TOML); every key is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// After the last result, keep answering "finished" this long so workers exit cleanly.
    pub grace_s: f64,
    /// `run`: how long the registry and corrector may take to come up.
    pub startup_timeout_s: f64,
    /// `run`: restarts of crashed workers allowed in all (default: twice the worker count).
    pub worker_restarts: Option<u32>,
    /// Live leases one worker may hold at once.
    pub max_leases_per_worker: usize,
    /// Live leases the workers of one identity (their ids' part before the first '.') may hold
    /// together.
    pub max_leases_per_identity: usize,
    /// A job whose lease holders report an error this many times is recorded as failed.
    pub max_attempts: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            grace_s: 1.5,
            startup_timeout_s: 60.0,
            worker_restarts: None,
            max_leases_per_worker: jobs::Limits::DEFAULT.max_leases_per_worker,
            max_leases_per_identity: jobs::Limits::DEFAULT.max_leases_per_identity,
            max_attempts: jobs::Limits::DEFAULT.max_attempts,
        }
    }
}

impl Config {
    /// Every value inside its range; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        if !(self.grace_s >= 0.0 && self.grace_s <= 600.0) {
            anyhow::bail!("grace_s must be in [0, 600] s, got {}", self.grace_s);
        }
        if !(self.startup_timeout_s >= 1.0 && self.startup_timeout_s <= 3600.0) {
            anyhow::bail!(
                "startup_timeout_s must be in [1, 3600] s, got {}",
                self.startup_timeout_s
            );
        }
        if !(1..=64).contains(&self.max_leases_per_worker) {
            anyhow::bail!(
                "max_leases_per_worker must be in [1, 64], got {}",
                self.max_leases_per_worker
            );
        }
        if !(1..=100_000).contains(&self.max_leases_per_identity) {
            anyhow::bail!(
                "max_leases_per_identity must be in [1, 100000], got {}",
                self.max_leases_per_identity
            );
        }
        if !(1..=100).contains(&self.max_attempts) {
            anyhow::bail!(
                "max_attempts must be in [1, 100], got {}",
                self.max_attempts
            );
        }
        Ok(())
    }
}

/// `run.json` in a run directory: what `--resume` needs to rebuild the same jobs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunManifest {
    pub run: String,
    /// The experiment file, absolute (its scenario paths are relative to it).
    pub experiment: std::path::PathBuf,
    pub episodes: u32,
    /// [`jobs_digest`] of the run's jobs.
    pub jobs_digest: String,
}

impl RunManifest {
    pub const FILE: &str = "run.json";

    pub fn write(&self, dir: &std::path::Path) -> anyhow::Result<()> {
        report::write_atomic(
            &dir.join(Self::FILE),
            &(serde_json::to_string_pretty(self)? + "\n"),
        )
    }

    pub fn read(dir: &std::path::Path) -> anyhow::Result<Self> {
        let path = dir.join(Self::FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            anyhow::anyhow!(
                "cannot read {}: {e} (is it a run directory?)",
                path.display()
            )
        })?;
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("invalid {}: {e}", path.display()))
    }
}

/// A digest of every job of a run (FNV-1a over the encoded job specs): a resumed run must
/// hand out exactly the jobs the journal's results belong to.
pub fn jobs_digest(experiment: &experiment::Experiment, run: &str) -> String {
    use ikq_proto::Message;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (_, spec) in experiment.jobs(run) {
        for b in spec.encode_to_vec() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// `YYYYmmdd-HHMMSS` in UTC, for run names and directories.
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let [year, month, day, h, m, s] = utc_civil(t);
    format!("{year:04}{month:02}{day:02}-{h:02}{m:02}{s:02}")
}

/// `t` in UTC as RFC 3339 to the second (`2026-12-16T19:08:28Z`).
pub fn utc_rfc3339(t: std::time::SystemTime) -> String {
    let [year, month, day, h, m, s] = utc_civil(t);
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}Z")
}

/// Year, month, day, hour, minute, second of `t` in UTC.
fn utc_civil(t: std::time::SystemTime) -> [i64; 6] {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, (secs % 86_400) as i64);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    [year, month, day, rem / 3600, rem % 3600 / 60, rem % 60]
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamp_formats_known_instants() {
        let at = |s| std::time::UNIX_EPOCH + std::time::Duration::from_secs(s);
        assert_eq!(super::utc_stamp(at(0)), "19700101-000000");
        assert_eq!(super::utc_stamp(at(951_782_400 + 3661)), "20000229-010101");
        assert_eq!(super::utc_stamp(at(1_765_756_800)), "20251215-000000");
        assert_eq!(
            super::utc_rfc3339(at(951_782_400 + 3661)),
            "2000-02-29T01:01:01Z"
        );
    }
}
