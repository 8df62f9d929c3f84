//! The episode orchestrator: experiment files expanded into episode jobs ([`experiment`]),
//! leased to workers and counted exactly once ([`jobs`]), served over Zenoh ([`serve`]),
//! summarised like the paper's Table I ([`report`]); [`launch`] runs the whole system locally.

pub mod experiment;
pub mod jobs;
pub mod launch;
pub mod report;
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
}

impl Default for Config {
    fn default() -> Self {
        Self {
            grace_s: 1.5,
            startup_timeout_s: 60.0,
            worker_restarts: None,
        }
    }
}

/// `YYYYmmdd-HHMMSS` in UTC, for run names and directories.
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamp_formats_known_instants() {
        let at = |s| std::time::UNIX_EPOCH + std::time::Duration::from_secs(s);
        assert_eq!(super::utc_stamp(at(0)), "19700101-000000");
        assert_eq!(super::utc_stamp(at(951_782_400 + 3661)), "20000229-010101");
        assert_eq!(super::utc_stamp(at(1_765_756_800)), "20251215-000000");
    }
}
