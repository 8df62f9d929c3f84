//! The registry's state file as an append-only journal: one JSON line per accepted update
//! (the world's whole new state), fsync'd before the update is answered. An update costs the
//! size of that world, not of the registry (REL-3). Replaying the journal gives every world's
//! last line; when the journal holds many more lines than worlds it is compacted (written
//! whole to a temporary file, fsync'd, renamed over the journal, directory fsync'd).
//!
//! A crash can leave the last line half written: that line is ignored (its update was never
//! answered). Any other unreadable line is an error: better refuse to start than serve a wrong
//! scene.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use ikinqp::Obstacle;
use serde::{Deserialize, Serialize};

/// One world's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub version: u64,
    pub obstacles: Vec<Obstacle>,
}

#[derive(Debug, Serialize, Deserialize)]
struct Line {
    world: String,
    #[serde(flatten)]
    state: World,
}

/// Compact when the journal has this many lines more than twice the worlds.
const COMPACT_SLACK_LINES: usize = 1024;

#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    lines: usize,
}

/// One journal line (with its newline) for `world`'s state.
fn line(world: &str, state: &World) -> std::io::Result<String> {
    let text = serde_json::to_string(&Line {
        world: world.to_owned(),
        state: state.clone(),
    })
    .map_err(std::io::Error::other)?;
    Ok(text + "\n")
}

impl Journal {
    /// Open (or create) the journal at `path` and replay it.
    pub fn open(path: &Path) -> anyhow::Result<(Self, BTreeMap<String, World>)> {
        let mut worlds: BTreeMap<String, World> = BTreeMap::new();
        let mut lines = 0;
        if path.exists() {
            let text = std::fs::read_to_string(path)?;
            // Only a last line without its newline can be half written; every complete line
            // must read back.
            let torn = !text.is_empty() && !text.ends_with('\n');
            let all: Vec<&str> = text.lines().collect();
            let n = all.len();
            for (i, text) in all.into_iter().enumerate() {
                if text.trim().is_empty() {
                    continue;
                }
                match serde_json::from_str::<Line>(text) {
                    Ok(line) => {
                        if let Some(old) = worlds.get(&line.world)
                            && old.version >= line.state.version
                        {
                            anyhow::bail!(
                                "corrupt state file {} line {}: world {:?} goes from version {} back to {}",
                                path.display(),
                                i + 1,
                                line.world,
                                old.version,
                                line.state.version
                            );
                        }
                        worlds.insert(line.world, line.state);
                        lines += 1;
                    }
                    Err(e) if torn && i + 1 == n => {
                        tracing::warn!(path = %path.display(), error = %e, "ignoring a half-written last journal line");
                    }
                    Err(e) => {
                        anyhow::bail!("corrupt state file {} line {}: {e}", path.display(), i + 1)
                    }
                }
            }
        }
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let mut journal = Self {
            path: path.to_owned(),
            file,
            lines,
        };
        // Start from a clean file (drops a torn last line and old history).
        journal.compact(&worlds)?;
        Ok((journal, worlds))
    }

    /// Append one world's new state, durably.
    pub fn append(&mut self, world: &str, state: &World) -> std::io::Result<()> {
        self.file.write_all(line(world, state)?.as_bytes())?;
        self.file.sync_data()?;
        self.lines += 1;
        Ok(())
    }

    /// Whether the journal has grown enough beyond the live state to be rewritten.
    pub fn wants_compaction(&self, worlds: usize) -> bool {
        self.lines > 2 * worlds + COMPACT_SLACK_LINES
    }

    /// Rewrite the journal as one line per world.
    pub fn compact(&mut self, worlds: &BTreeMap<String, World>) -> std::io::Result<()> {
        let mut text = String::new();
        for (world, state) in worlds {
            text.push_str(&line(world, state)?);
        }
        ikq_common::durable::write_atomic(&self.path, text.as_bytes())?;
        self.file = OpenOptions::new().append(true).open(&self.path)?;
        self.lines = worlds.len();
        Ok(())
    }

    pub fn lines(&self) -> usize {
        self.lines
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
    fn replay_keeps_each_worlds_last_line_and_ignores_a_torn_tail() {
        let dir = std::env::temp_dir().join(format!("ikq-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.jsonl");
        let _ = std::fs::remove_file(&path);
        {
            let (mut j, worlds) = Journal::open(&path).unwrap();
            assert!(worlds.is_empty());
            j.append("a", &world(1)).unwrap();
            j.append("b", &world(2)).unwrap();
            j.append("a", &world(3)).unwrap();
        }
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"{\"world\":\"b\",\"vers").unwrap(); // a crash mid-write
        drop(f);
        let (j, worlds) = Journal::open(&path).unwrap();
        assert_eq!(worlds["a"], world(3));
        assert_eq!(worlds["b"], world(2));
        assert_eq!(j.lines(), 2, "compacted on open");
        std::fs::write(
            &path,
            "garbage\n{\"world\":\"a\",\"version\":1,\"obstacles\":[]}\n",
        )
        .unwrap();
        assert!(
            Journal::open(&path).is_err(),
            "a corrupt middle line is an error"
        );
        let line = |v: i64| format!("{{\"world\":\"a\",\"version\":{v},\"obstacles\":[]}}\n");
        std::fs::write(&path, line(1) + &line(-1)).unwrap();
        assert!(
            Journal::open(&path).is_err(),
            "a complete bad last line is no torn write"
        );
        std::fs::write(&path, line(9) + &line(3)).unwrap();
        assert!(Journal::open(&path).is_err(), "versions never go back");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
