//! A local run's secret and its services' state, kept out of its results directory: users share
//! and commit results, and whoever has a run's scene key can sign scenes its corrector takes
//! (SEC-6). `<state dir>/runs/<run>/` holds the run's scene key and the registry's state file
//! (sealed with a key derived from it, SEC-25); directories 0700, files 0600. A run that finished
//! with every job counted has its directory removed; `--resume` on the same machine finds it,
//! elsewhere a fresh key is made (every service starts again, so no scene of before is needed).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The state directory: `flag`, else `$IKQ_STATE_DIR`, else `$XDG_STATE_HOME/ikq`, else
/// `$HOME/.local/state/ikq`.
pub fn state_root(flag: Option<&Path>) -> Result<PathBuf> {
    let var = |name: &str| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if let Some(dir) = flag.map(Path::to_path_buf).or_else(|| var("IKQ_STATE_DIR")) {
        return Ok(dir);
    }
    if let Some(dir) = var("XDG_STATE_HOME") {
        return Ok(dir.join("ikq"));
    }
    match var("HOME") {
        Some(home) => Ok(home.join(".local").join("state").join("ikq")),
        None => bail!("no state directory: give --state-dir (or set IKQ_STATE_DIR or HOME)"),
    }
}

/// One run's private directory.
#[derive(Debug)]
pub struct RunState {
    dir: PathBuf,
}

impl RunState {
    /// The directory of `run` under `root`, made private; a scene key and registry state that
    /// an older orchestrator left in the results directory `out` are moved in.
    pub fn open(root: &Path, run: &str, out: &Path) -> Result<Self> {
        if run.is_empty()
            || run.starts_with('.')
            || !run
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
        {
            bail!("run {run:?}: a run name is letters, digits, '.', '_' and '-', not first '.'");
        }
        let dir = root.join("runs").join(run);
        private_dirs(&dir)?;
        let state = Self { dir };
        for (old, new) in [
            (out.join("scene.key"), state.scene_key()),
            (out.join("registry.state"), state.registry_state()),
        ] {
            if old.is_file() && !new.exists() {
                std::fs::rename(&old, &new)
                    .or_else(|_| std::fs::copy(&old, &new).and_then(|_| std::fs::remove_file(&old)))
                    .with_context(|| {
                        format!("cannot move {} to {}", old.display(), new.display())
                    })?;
            }
        }
        Ok(state)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn scene_key(&self) -> PathBuf {
        self.dir.join("scene.key")
    }

    pub fn registry_state(&self) -> PathBuf {
        self.dir.join("registry.state")
    }

    /// The run is over: nothing to resume, nothing to keep.
    pub fn remove(self) -> Result<()> {
        std::fs::remove_dir_all(&self.dir)
            .with_context(|| format!("cannot remove {}", self.dir.display()))
    }
}

/// `dir` and any parent it makes, mode 0700; an existing `dir` is made 0700 too.
fn private_dirs(dir: &Path) -> Result<()> {
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
    builder
        .create(dir)
        .with_context(|| format!("cannot create the state directory {}", dir.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))?;
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ikq-private-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// The run's directory is private and outside the results; an older run's key and state
    /// move in from the results directory; a finished run leaves nothing.
    #[test]
    fn a_runs_secret_lives_outside_its_results_and_goes_with_the_run() {
        let (root, out) = (scratch("root"), scratch("out"));
        std::fs::write(out.join("scene.key"), "k\n").unwrap();
        std::fs::write(out.join("registry.state"), "s").unwrap();
        let state = RunState::open(&root, "table1-20261224-090127", &out).unwrap();
        assert!(state.dir().starts_with(&root) && !state.dir().starts_with(&out));
        assert_eq!(std::fs::read_to_string(state.scene_key()).unwrap(), "k\n");
        assert_eq!(
            std::fs::read_to_string(state.registry_state()).unwrap(),
            "s"
        );
        assert!(!out.join("scene.key").exists() && !out.join("registry.state").exists());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(state.dir()).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o700);
        }
        let dir = state.dir().to_path_buf();
        state.remove().unwrap();
        assert!(!dir.exists());
        for bad in ["", "..", ".hidden", "a/b", "a b"] {
            assert!(RunState::open(&root, bad, &out).is_err(), "{bad:?}");
        }
        assert_eq!(
            state_root(Some(Path::new("/x"))).unwrap(),
            PathBuf::from("/x")
        );
        std::fs::remove_dir_all(&root).unwrap();
        std::fs::remove_dir_all(&out).unwrap();
    }
}
