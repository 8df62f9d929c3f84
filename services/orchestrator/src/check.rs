//! An experiment checked before anything starts: the file itself ([`Experiment::load`]), every
//! scenario by the workers' own parser, and the policy the workers will run, by the workers'
//! own loader (`ikq-worker --check-scenarios [--policy SPEC]`: the scenarios' sources and TOML
//! texts as JSON on stdin; it names each broken one by file and field, and a policy that does
//! not load or does not fit the task's observation and action). One parser, the Python one that
//! builds the simulation, so the check and the episodes never disagree.

use std::io::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use crate::experiment::Experiment;

/// How long the worker's parser may take before the check gives up.
const CHECK_TIMEOUT: Duration = Duration::from_secs(30);

/// The JSON the worker's `--check-scenarios` reads.
pub fn scenarios_json(experiment: &Experiment) -> String {
    let list: Vec<_> = experiment
        .scenarios
        .iter()
        .map(|s| serde_json::json!({"source": s.source, "toml": s.toml}))
        .collect();
    serde_json::Value::Array(list).to_string()
}

/// Every scenario of `experiment` through `worker --check-scenarios`; the error is the
/// worker's message (one line per broken scenario, naming its file and field).
pub fn check_scenarios(worker: &Path, experiment: &Experiment, policy: Option<&str>) -> Result<()> {
    let mut command = Command::new(worker);
    command.arg("--check-scenarios");
    if let Some(policy) = policy {
        command.arg("--policy").arg(policy);
    }
    let mut child = command
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {} to check the scenarios", worker.display()))?;
    if let Some(mut stdin) = child.stdin.take() {
        stdin.write_all(scenarios_json(experiment).as_bytes())?;
    }
    // Read stderr while waiting, so a chatty parser cannot fill the pipe and stall.
    let reader = child.stderr.take().map(|mut stderr| {
        std::thread::spawn(move || {
            let mut err = String::new();
            let _ = std::io::Read::read_to_string(&mut stderr, &mut err);
            err
        })
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if started.elapsed() > CHECK_TIMEOUT {
            let _ = child.kill();
            bail!(
                "{} took over {CHECK_TIMEOUT:?} to check the scenarios",
                worker.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let err = reader.and_then(|r| r.join().ok()).unwrap_or_default();
    match (status.success(), err.trim()) {
        (true, _) => Ok(()),
        (false, "") => bail!(
            "{} --check-scenarios failed ({status}) without saying why",
            worker.display()
        ),
        (false, message) => bail!("{message}"),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_workers_input_names_every_scenario_by_its_source() {
        let e = Experiment::parse(
            "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\", \"far-away\"]\n",
            Path::new("."),
            Path::new("x.toml"),
        )
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&scenarios_json(&e)).unwrap();
        let sources: Vec<_> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["source"].clone())
            .collect();
        assert_eq!(sources, ["shipped middle", "shipped far-away"]);
        assert!(v[0]["toml"].as_str().unwrap().contains("name = \"middle\""));
    }
}
