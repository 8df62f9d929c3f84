//! The run's journal (REL-1): every result and error the job table accepted, appended to
//! `<out>/journal.binpb` as sealed records (`ikq_common::sealed`: a length, a checksum of it,
//! the `JobResult` message, a checksum of the record and its place) and fsync'd before the
//! worker gets its acknowledgement. `--resume DIR` replays it, so a run whose orchestrator
//! died (even by kill -9) loses nothing it acknowledged.
//!
//! A crash can leave the last record half written (its result was never acknowledged, so the
//! worker retries or the job runs again): it is dropped on open. Anything else that does not
//! check (a flipped bit, a record moved, deleted or added, a special file) refuses the resume,
//! naming the offset (SEC-25).

use std::path::Path;

use anyhow::{Context, Result, bail};
use ikq_common::sealed::{Seal, SealedFile};
use ikq_proto::{JobResult, Message};

/// The journal's file name inside a run directory.
pub const FILE: &str = "journal.binpb";

/// Largest record: a result as large as the service takes, with room for what the job table
/// adds to it.
pub const MAX_RECORD_BYTES: usize = 2 * crate::result_check::MAX_RESULT_BYTES;

#[derive(Debug)]
pub struct Journal(SealedFile);

impl Journal {
    /// Open `dir`'s journal for appending, creating it if absent; returns what it holds.
    pub fn open(dir: &Path) -> Result<(Self, Vec<JobResult>)> {
        let path = dir.join(FILE);
        let (file, payloads) = SealedFile::open(&path, Seal::checksum(), MAX_RECORD_BYTES)?;
        let records = payloads
            .iter()
            .enumerate()
            .map(|(i, p)| {
                JobResult::decode(p.as_slice())
                    .with_context(|| format!("{}: record {i} is not a result", path.display()))
            })
            .collect::<Result<_>>()?;
        Ok((Self(file), records))
    }

    /// Append one record and make it durable.
    pub fn append(&mut self, record: &JobResult) -> std::io::Result<()> {
        self.0.append(&record.encode_to_vec())
    }

    pub fn path(&self) -> &Path {
        self.0.path()
    }
}

/// Refuse to append to a run directory's journal from a different experiment file.
pub fn check_same_experiment(dir: &Path, experiment: &Path) -> Result<()> {
    let kept = dir.join("experiment.toml");
    let (a, b) = (std::fs::read(&kept)?, std::fs::read(experiment)?);
    if a != b {
        bail!(
            "{} holds a run of another experiment file than {}",
            dir.display(),
            experiment.display()
        );
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn record(job: &str) -> JobResult {
        JobResult {
            lease_id: "l".into(),
            job_id: job.into(),
            worker_id: "w".into(),
            ..Default::default()
        }
    }

    #[test]
    fn records_survive_reopening_a_torn_tail_is_dropped_and_a_changed_value_refused() {
        let dir = std::env::temp_dir().join(format!("ikq-orch-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let ids = |old: &[JobResult]| old.iter().map(|r| r.job_id.clone()).collect::<Vec<_>>();
        {
            let (mut j, old) = Journal::open(&dir).unwrap();
            assert!(old.is_empty());
            j.append(&record("a")).unwrap();
            j.append(&record("b")).unwrap();
        }
        let two = std::fs::read(dir.join(FILE)).unwrap();
        {
            let (mut j, _) = Journal::open(&dir).unwrap();
            j.append(&record("c")).unwrap();
        }
        // A crash in the middle of the third append.
        let three = std::fs::read(dir.join(FILE)).unwrap();
        std::fs::write(dir.join(FILE), &three[..three.len() - 2]).unwrap();
        let (mut j, old) = Journal::open(&dir).unwrap();
        assert_eq!(ids(&old), ["a", "b"]);
        assert_eq!(std::fs::read(dir.join(FILE)).unwrap(), two);
        j.append(&record("d")).unwrap();
        let (_, old) = Journal::open(&dir).unwrap();
        assert_eq!(ids(&old), ["a", "b", "d"]);
        // One changed byte inside an acknowledged result (the job "b" made "c").
        let mut bad = std::fs::read(dir.join(FILE)).unwrap();
        let at = bad.windows(3).position(|w| w == b"\x12\x01b").unwrap() + 2;
        bad[at] = b'c';
        std::fs::write(dir.join(FILE), &bad).unwrap();
        let e = format!("{:#}", Journal::open(&dir).unwrap_err());
        assert!(e.contains("at byte") && e.contains("not check"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
