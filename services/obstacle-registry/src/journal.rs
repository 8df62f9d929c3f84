//! The registry's state file as an append-only journal of sealed records
//! (`ikq_common::sealed`): one JSON record per accepted update (the world's whole new state),
//! fsync'd before the update is answered. An update costs the size of that world, not of the
//! registry (REL-3). Replaying the journal gives every world's last record; when the journal
//! holds many more records than worlds it is compacted (written whole to a temporary file,
//! fsync'd, renamed over the journal, directory fsync'd).
//!
//! With the registry's scene key the records are keyed (a key derived from it): a state file
//! edited by hand, even into valid JSON, refuses the start (SEC-25); without a key they carry
//! a checksum. A crash can leave the last record half written: it is dropped (its update was
//! never answered). Anything else that does not check, a field this registry does not know, or
//! a version that goes back is an error: better refuse to start than serve a wrong scene.

use std::collections::BTreeMap;
use std::path::Path;

use ikinqp::Obstacle;
use ikq_common::sealed::{Seal, SealedFile};
use serde::{Deserialize, Serialize};

/// One world's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub version: u64,
    pub obstacles: Vec<Obstacle>,
}

/// One record: a world and its state.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Record {
    world: String,
    version: u64,
    obstacles: Vec<Obstacle>,
}

/// Compact when the journal has this many records more than twice the worlds.
const COMPACT_SLACK_RECORDS: usize = 1024;

/// Largest record: a world of `ikinqp::MAX_OBSTACLES` obstacles fits several times over.
pub const MAX_RECORD_BYTES: usize = 4 * 1024 * 1024;

#[derive(Debug)]
pub struct Journal(SealedFile);

/// One record for `world`'s state.
fn record(world: &str, state: &World) -> std::io::Result<Vec<u8>> {
    serde_json::to_vec(&Record {
        world: world.to_owned(),
        version: state.version,
        obstacles: state.obstacles.clone(),
    })
    .map_err(std::io::Error::other)
}

impl Journal {
    /// Open (or create) the journal at `path`, sealed with `seal`, and replay it.
    pub fn open(path: &Path, seal: Seal) -> anyhow::Result<(Self, BTreeMap<String, World>)> {
        let (file, payloads) = SealedFile::open(path, seal, MAX_RECORD_BYTES)?;
        let mut worlds: BTreeMap<String, World> = BTreeMap::new();
        for (i, bytes) in payloads.iter().enumerate() {
            let r: Record = serde_json::from_slice(bytes).map_err(|e| {
                anyhow::anyhow!("corrupt state file {} record {i}: {e}", path.display())
            })?;
            if let Some(old) = worlds.get(&r.world)
                && old.version >= r.version
            {
                anyhow::bail!(
                    "corrupt state file {} record {i}: world {:?} goes from version {} back to {}",
                    path.display(),
                    r.world,
                    old.version,
                    r.version
                );
            }
            worlds.insert(
                r.world,
                World {
                    version: r.version,
                    obstacles: r.obstacles,
                },
            );
        }
        let mut journal = Self(file);
        // Start from a compact file (drops old history).
        journal.compact(&worlds)?;
        Ok((journal, worlds))
    }

    /// Append one world's new state, durably.
    pub fn append(&mut self, world: &str, state: &World) -> std::io::Result<()> {
        self.0.append(&record(world, state)?)
    }

    /// Whether the journal has grown enough beyond the live state to be rewritten.
    pub fn wants_compaction(&self, worlds: usize) -> bool {
        self.records() > 2 * worlds + COMPACT_SLACK_RECORDS
    }

    /// Rewrite the journal as one record per world.
    pub fn compact(&mut self, worlds: &BTreeMap<String, World>) -> std::io::Result<()> {
        let records = worlds
            .iter()
            .map(|(world, state)| record(world, state))
            .collect::<std::io::Result<Vec<_>>>()?;
        self.0.rewrite(records.iter().map(Vec::as_slice))
    }

    /// Records in the journal.
    pub fn records(&self) -> usize {
        self.0.records() as usize
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn world(v: u64) -> World {
        World {
            version: v,
            obstacles: Vec::new(),
        }
    }

    #[test]
    fn replay_keeps_each_worlds_last_record_and_refuses_what_it_did_not_write() {
        let dir = std::env::temp_dir().join(format!("ikq-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.journal");
        let _ = std::fs::remove_file(&path);
        let key = Seal::keyed(&[3; 32]);
        {
            let (mut j, worlds) = Journal::open(&path, key.clone()).unwrap();
            assert!(worlds.is_empty());
            j.append("a", &world(1)).unwrap();
            j.append("b", &world(2)).unwrap();
            j.append("a", &world(3)).unwrap();
        }
        let whole = std::fs::read(&path).unwrap();
        std::fs::write(&path, &whole[..whole.len() - 5]).unwrap(); // a crash mid-write
        let (j, worlds) = Journal::open(&path, key.clone()).unwrap();
        assert_eq!(worlds["a"], world(1));
        assert_eq!(worlds["b"], world(2));
        assert_eq!(j.records(), 2, "compacted on open");
        // Edited by hand: the version of "a" in its record changed (still valid JSON).
        let mut bad = std::fs::read(&path).unwrap();
        let at = bad.windows(11).position(|w| w == b"\"version\":1").unwrap() + 10;
        bad[at] = b'7';
        std::fs::write(&path, &bad).unwrap();
        let e = format!("{:#}", Journal::open(&path, key.clone()).unwrap_err());
        assert!(e.contains("at byte") && e.contains("not check"), "{e}");
        // Valid records the registry never wrote (another key, or none) are refused.
        let _ = std::fs::remove_file(&path);
        {
            let (mut j, _) = Journal::open(&path, Seal::keyed(&[4; 32])).unwrap();
            j.append("a", &world(1)).unwrap();
        }
        assert!(Journal::open(&path, key.clone()).is_err());
        assert!(Journal::open(&path, Seal::checksum()).is_err());
        // A sealed record with a field this registry does not know, or a version going back.
        for records in [
            vec![&b"{\"world\":\"a\",\"version\":1,\"obstacles\":[],\"x\":1}"[..]],
            vec![
                &b"{\"world\":\"a\",\"version\":9,\"obstacles\":[]}"[..],
                b"{\"world\":\"a\",\"version\":3,\"obstacles\":[]}",
            ],
        ] {
            let _ = std::fs::remove_file(&path);
            let (mut f, _) = SealedFile::open(&path, key.clone(), MAX_RECORD_BYTES).unwrap();
            for r in records {
                f.append(r).unwrap();
            }
            assert!(Journal::open(&path, key.clone()).is_err());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
