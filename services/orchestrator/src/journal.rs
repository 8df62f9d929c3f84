//! The run's journal (REL-1): every result and error the job table accepted, appended to
//! `<out>/journal.binpb` as length-delimited `JobResult` messages and fsync'd before the worker
//! gets its acknowledgement. `--resume DIR` replays it, so a run whose orchestrator died
//! (even by kill -9) loses nothing it acknowledged.
//!
//! A crash can leave the last record half written (its result was never acknowledged, so the
//! worker retries or the job runs again): it is dropped on open. An unreadable record before
//! the end is an error.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ikq_proto::{JobResult, Message};

/// The journal's file name inside a run directory.
pub const FILE: &str = "journal.binpb";

#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
}

/// Decode every complete record of `bytes`; returns them and the length of the complete part.
fn records(bytes: &[u8]) -> Result<(Vec<JobResult>, usize)> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let mut rest = &bytes[at..];
        let Ok(len) = prost::encoding::decode_varint(&mut rest) else {
            break; // a torn length prefix
        };
        let header = bytes.len() - at - rest.len();
        let Some(body) = rest.get(..len as usize) else {
            break; // a torn record
        };
        let record = JobResult::decode(body)
            .with_context(|| format!("corrupt journal record at byte {at}"))?;
        out.push(record);
        at += header + len as usize;
    }
    Ok((out, at))
}

impl Journal {
    /// Open `dir`'s journal for appending, creating it if absent; returns what it holds.
    pub fn open(dir: &Path) -> Result<(Self, Vec<JobResult>)> {
        let path = dir.join(FILE);
        let existing = if path.exists() {
            let bytes =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            let (records, complete) = records(&bytes)?;
            if complete < bytes.len() {
                tracing::warn!(
                    path = %path.display(),
                    dropped_bytes = bytes.len() - complete,
                    "dropping a half-written last journal record"
                );
                let f = OpenOptions::new().write(true).open(&path)?;
                f.set_len(complete as u64)?;
                f.sync_all()?;
            }
            records
        } else {
            Vec::new()
        };
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        if existing.is_empty() {
            // The file's directory entry must survive a crash too.
            ikq_common::durable::sync_dir(&path)?;
        }
        Ok((Self { path, file }, existing))
    }

    /// Append one record and make it durable.
    pub fn append(&mut self, record: &JobResult) -> std::io::Result<()> {
        self.file
            .write_all(&record.encode_length_delimited_to_vec())?;
        self.file.sync_data()
    }

    pub fn path(&self) -> &Path {
        &self.path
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
    fn records_survive_reopening_and_a_torn_tail_is_dropped() {
        let dir = std::env::temp_dir().join(format!("ikq-orch-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        {
            let (mut j, old) = Journal::open(&dir).unwrap();
            assert!(old.is_empty());
            j.append(&record("a")).unwrap();
            j.append(&record("b")).unwrap();
        }
        // A crash in the middle of the third append.
        let third = record("c").encode_length_delimited_to_vec();
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.join(FILE))
            .unwrap();
        f.write_all(&third[..third.len() - 2]).unwrap();
        drop(f);
        let (mut j, old) = Journal::open(&dir).unwrap();
        let ids: Vec<_> = old.iter().map(|r| r.job_id.as_str()).collect();
        assert_eq!(ids, ["a", "b"]);
        j.append(&record("d")).unwrap();
        let (_, old) = Journal::open(&dir).unwrap();
        let ids: Vec<_> = old.iter().map(|r| r.job_id.as_str()).collect();
        assert_eq!(ids, ["a", "b", "d"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
