//! Where a run's numbers come from: `summary.json`'s `provenance` block. The orchestrator's
//! build (git revision and dirty flag at build time, its version, zenoh's), the machine it ran
//! on, start and end times, the experiment file (path and text), the resolved corrector
//! parameters (beside it in `summary.json`), and what every counted worker reported it runs
//! (`JobResult.software`: Python, robosuite, MuJoCo, the policy's digest, ...).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::SystemTime;

use ikq_proto::{Build, Machine, Provenance, Software};

/// `summary.json`'s layout version: 2 added `schema_version` and `provenance`; 3 is
/// `ikq.v1.RunSummary` (report.proto), which nests each worker's software under `versions`.
pub const SCHEMA_VERSION: u32 = 3;

/// This binary's build facts (`ikq_common::build`).
pub fn build() -> Build {
    Build {
        ikq_version: env!("CARGO_PKG_VERSION").to_owned(),
        git_revision: ikq_common::build::GIT_REVISION.to_owned(),
        git_dirty: match ikq_common::build::GIT_DIRTY {
            "true" => Some(true),
            "false" => Some(false),
            _ => None,
        },
        zenoh_version: ikq_common::build::ZENOH_VERSION.to_owned(),
    }
}

/// The machine this runs on.
pub fn machine() -> Machine {
    let hostname = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_owned())
        .or_else(|_| std::env::var("HOSTNAME"))
        .unwrap_or_default();
    Machine {
        hostname,
        os: std::env::consts::OS.to_owned(),
        arch: std::env::consts::ARCH.to_owned(),
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get() as u64),
    }
}

/// The provenance of the run in `out`, started at `started_at`, ending now; `workers` is what
/// each counted worker reported it runs.
pub fn collect(
    out: &Path,
    experiment_file: &Path,
    started_at: SystemTime,
    workers: &BTreeMap<String, BTreeMap<String, String>>,
) -> Provenance {
    Provenance {
        orchestrator: Some(build()),
        machine: Some(machine()),
        started_at: crate::utc_rfc3339(started_at),
        ended_at: crate::utc_rfc3339(SystemTime::now()),
        experiment_file: experiment_file.display().to_string(),
        experiment_toml: std::fs::read_to_string(out.join("experiment.toml")).unwrap_or_default(),
        workers: workers
            .iter()
            .map(|(id, versions)| {
                let versions = versions.clone();
                (id.clone(), Software { versions })
            })
            .collect(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn build_facts_come_from_this_checkout() {
        let b = build();
        assert_eq!(b.ikq_version, env!("CARGO_PKG_VERSION"));
        // Built in CI and here from a git checkout: a full revision, and a zenoh version that
        // is the one Cargo.lock pins.
        assert_eq!(b.git_revision.len(), 40, "{b:?}");
        assert!(b.git_dirty.is_some());
        let lock =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
                .unwrap();
        let pinned = format!("name = \"zenoh\"\nversion = \"{}\"", b.zenoh_version);
        assert!(lock.contains(&pinned), "{pinned}");
    }
}
