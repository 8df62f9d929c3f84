//! Build facts for `--version` and a run's provenance: the git revision these crates were built
//! from (and whether tracked files differed from it then), and the zenoh version in
//! Cargo.lock. Outside a git checkout (a container build without `.git`) the revision is empty.
//! Rebuilt when HEAD moves (a commit, a checkout), not on every edit: the dirty flag is the
//! one of the last build after the revision changed.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let rev = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = if rev.is_empty() {
        String::new()
    } else {
        git(&["status", "--porcelain", "--untracked-files=no"])
            .map(|s| (!s.is_empty()).to_string())
            .unwrap_or_default()
    };
    println!("cargo:rustc-env=IKQ_GIT_REVISION={rev}");
    let short = if rev.is_empty() {
        "unknown"
    } else {
        &rev[..12.min(rev.len())]
    };
    let mark = if dirty == "true" { "+dirty" } else { "" };
    println!("cargo:rustc-env=IKQ_GIT_REVISION_SHORT={short}{mark}");
    println!("cargo:rustc-env=IKQ_GIT_DIRTY={dirty}");
    if let Some(top) = git(&["rev-parse", "--absolute-git-dir"]) {
        for f in ["HEAD", "refs/heads", "packed-refs"] {
            let p = Path::new(&top).join(f);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    let lock = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../Cargo.lock");
    println!("cargo:rerun-if-changed={}", lock.display());
    let text = std::fs::read_to_string(&lock).unwrap_or_default();
    let zenoh = text
        .split("[[package]]")
        .find(|p| p.contains("\nname = \"zenoh\"\n"))
        .and_then(|p| p.lines().find_map(|l| l.strip_prefix("version = \"")))
        .map(|v| v.trim_end_matches('"').to_owned())
        .unwrap_or_default();
    println!("cargo:rustc-env=IKQ_ZENOH_VERSION={zenoh}");
}
