//! Experiment files (TOML): which scenarios, modes and n to run, how many episodes, and the
//! corrector parameter overrides; expanded into episode jobs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ikinqp::Params;
use ikq_proto::{CorrectorParams, JobSpec, Mode, keys};
use serde::Deserialize;

/// The corrector parameters a shipped robot gets when an experiment sets none (its model's
/// controller block).
pub fn robot_defaults(robot: &str) -> Result<Params, String> {
    ikinqp::AnyCorrector::load(robot)
        .map(|c| c.default_params())
        .map_err(|e| format!("the shipped robot model {robot}: {e}"))
}

/// The robot a scenario without `robot` runs (the scenario files' default).
pub fn default_robot() -> &'static str {
    ikinqp::model::shipped_names()[0]
}

/// Scenarios that ship with the package, by name (the top-level `scenarios/`, which the Python
/// package reads as its own data).
pub const SHIPPED_SCENARIOS: &[(&str, &str)] = &[
    ("train", include_str!("../../../scenarios/train.toml")),
    ("middle", include_str!("../../../scenarios/middle.toml")),
    (
        "partial-block",
        include_str!("../../../scenarios/partial-block.toml"),
    ),
    ("far-away", include_str!("../../../scenarios/far-away.toml")),
    (
        "panda-train",
        include_str!("../../../scenarios/panda-train.toml"),
    ),
    (
        "panda-middle",
        include_str!("../../../scenarios/panda-middle.toml"),
    ),
    (
        "panda-partial-block",
        include_str!("../../../scenarios/panda-partial-block.toml"),
    ),
    (
        "panda-far-away",
        include_str!("../../../scenarios/panda-far-away.toml"),
    ),
    (
        "reach-across",
        include_str!("../../../scenarios/reach-across.toml"),
    ),
    ("handover", include_str!("../../../scenarios/handover.toml")),
    (
        "moving-box",
        include_str!("../../../scenarios/moving-box.toml"),
    ),
    (
        "iiwa-train",
        include_str!("../../../scenarios/iiwa-train.toml"),
    ),
    (
        "iiwa-middle",
        include_str!("../../../scenarios/iiwa-middle.toml"),
    ),
    (
        "sawyer-train",
        include_str!("../../../scenarios/sawyer-train.toml"),
    ),
    (
        "sawyer-middle",
        include_str!("../../../scenarios/sawyer-middle.toml"),
    ),
    (
        "ur5e-train",
        include_str!("../../../scenarios/ur5e-train.toml"),
    ),
    (
        "ur5e-middle",
        include_str!("../../../scenarios/ur5e-middle.toml"),
    ),
    (
        "jaco-train",
        include_str!("../../../scenarios/jaco-train.toml"),
    ),
    (
        "jaco-middle",
        include_str!("../../../scenarios/jaco-middle.toml"),
    ),
    (
        "xarm7-train",
        include_str!("../../../scenarios/xarm7-train.toml"),
    ),
    (
        "xarm7-middle",
        include_str!("../../../scenarios/xarm7-middle.toml"),
    ),
];

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    // The OS error is in the message, not a `source`: `{:#}` would print it twice.
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("invalid experiment {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// `n_points = 7` or, for a sweep, `n_points = [4, 5, 6]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum NPoints {
    One(u32),
    Sweep(Vec<u32>),
}

fn default_n_points() -> NPoints {
    NPoints::One(7)
}
fn default_modes() -> Vec<String> {
    [Mode::Baseline, Mode::IkinqpRl]
        .map(|m| m.name().to_owned())
        .into()
}
fn default_lease_s() -> f64 {
    60.0
}
fn default_corrector_timeout_s() -> f64 {
    0.5
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentFile {
    name: String,
    episodes: u32,
    #[serde(default)]
    seed: u64,
    #[serde(default = "default_modes")]
    modes: Vec<String>,
    scenarios: Vec<String>,
    #[serde(default = "default_n_points")]
    n_points: NPoints,
    /// A lease not renewed for this long is handed to another worker.
    #[serde(default = "default_lease_s")]
    lease_s: f64,
    /// A correction not answered in this time makes the arm hold.
    #[serde(default = "default_corrector_timeout_s")]
    corrector_timeout_s: f64,
    /// Overrides of the robot's default corrector parameters (`ikq-corrector params`).
    #[serde(default)]
    corrector: toml::Table,
    /// The policy the workers run: a `.npz` path (relative to this file) or `module:factory`.
    policy: Option<String>,
}

/// A scenario of the experiment: its name (from the file's `name`), its robot (`robot`, a
/// shipped model), TOML text, and where it came from (`shipped <name>` or the file's path), for
/// messages.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub robot: String,
    pub toml: String,
    pub source: String,
}

/// A validated experiment.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub name: String,
    pub episodes: u32,
    pub seed: u64,
    pub modes: Vec<Mode>,
    pub scenarios: Vec<Scenario>,
    pub n_points: Vec<u32>,
    pub lease_s: f64,
    pub corrector_timeout_s: f64,
    /// The corrector's parameters of each scenario robot, fully resolved: that robot's
    /// defaults with the file's `[corrector]` overrides. Every job carries all of its robot's.
    pub params: BTreeMap<String, Params>,
    /// The policy the workers run (`ikq-worker --policy`): an absolute `.npz` path or
    /// `module:factory`; None = the robot's shipped policy.
    pub policy: Option<String>,
}

/// Whether a policy spec names `module:factory` (dotted Python identifiers, a colon, one
/// identifier; the worker's `ikq_sim.policy.load.FACTORY`) rather than a file.
pub fn is_factory(spec: &str) -> bool {
    let ident = |s: &str| {
        let mut chars = s.chars();
        chars
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    match spec.split_once(':') {
        Some((module, attr)) => module.split('.').all(ident) && ident(attr),
        None => false,
    }
}

/// A policy spec as the workers get it: `module:factory` as written; a path made absolute
/// against `base` and required to be a file.
pub fn resolve_policy(spec: &str, base: &Path) -> Result<String, String> {
    let path = base.join(spec);
    if is_factory(spec) && !path.exists() {
        return Ok(spec.to_owned());
    }
    if !path.is_file() {
        return Err(format!(
            "policy {spec:?}: no such file ({}), and not a module:factory name",
            path.display()
        ));
    }
    let path = std::fs::canonicalize(&path).map_err(|e| format!("policy {spec:?}: {e}"))?;
    Ok(path.display().to_string())
}

/// A cell of the results: scenario × mode (× n for the corrected mode).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellKey {
    pub scenario: String,
    pub mode: Mode,
    /// None for the baseline (the policy alone executes every action).
    pub n_points: Option<u32>,
}

/// The experiment's modes by name: at least one, each known, none twice.
fn parse_modes(names: &[String]) -> Result<Vec<Mode>, String> {
    if names.is_empty() {
        return Err("modes: give at least one of \"baseline\", \"ikinqp-rl\", \"shield\"".into());
    }
    let mut modes = Vec::new();
    for m in names {
        let Some(mode) = Mode::from_name(m) else {
            let valid: Vec<String> = Mode::RUN
                .iter()
                .map(|&m| format!("{:?}", m.name()))
                .collect();
            return Err(format!(
                "modes: unknown mode {m:?}; valid: {}",
                valid.join(", ")
            ));
        };
        if modes.contains(&mode) {
            return Err(format!("modes: {m:?} listed twice"));
        }
        modes.push(mode);
    }
    Ok(modes)
}

/// Each scenario's robot's corrector parameters: its defaults with the experiment's
/// `[corrector]` overrides, valid and expressible on the wire.
fn resolve_params(
    scenarios: &[Scenario],
    overrides: &serde_json::Value,
) -> Result<BTreeMap<String, Params>, String> {
    let mut params = BTreeMap::new();
    for s in scenarios {
        if !params.contains_key(&s.robot) {
            let resolved = Params::with_overrides(&robot_defaults(&s.robot)?, overrides)
                .map_err(|e| format!("[corrector] for {}: {e}", s.robot))?;
            ikq_wire::params_to_proto(&resolved)
                .map_err(|e| format!("[corrector] for {}: {e}", s.robot))?;
            params.insert(s.robot.clone(), resolved);
        }
    }
    Ok(params)
}

/// The points a correction returns under `p`: the start and one per step (`t1_s / dt_s`).
/// `n_points` counts the points executed after the start, so it is at most this; this many
/// (the paper's "all") executes every point after the start.
pub fn points_per_correction(p: &Params) -> u32 {
    u32::try_from(p.steps()).map_or(u32::MAX, |steps| steps.saturating_add(1))
}

/// The experiment's `n_points`: at least one, none twice, each in 1..= the points a correction
/// returns under every robot's parameters ([`points_per_correction`]).
fn parse_n_points(n: NPoints, params: &BTreeMap<String, Params>) -> Result<Vec<u32>, String> {
    let n_points = match n {
        NPoints::One(n) => vec![n],
        NPoints::Sweep(v) => v,
    };
    if n_points.is_empty() {
        return Err("n_points: give at least one value".into());
    }
    let Some((robot, most)) = params
        .iter()
        .map(|(robot, p)| (robot.as_str(), points_per_correction(p)))
        .min_by_key(|&(_, m)| m)
    else {
        return Err("scenarios: give at least one".into());
    };
    for (i, n) in n_points.iter().enumerate() {
        if !(1..=most).contains(n) {
            return Err(format!(
                "n_points[{i}] must be 1..={most} (the points of one correction of {robot}: \
                 t1_s / dt_s + 1), got {n}"
            ));
        }
        if n_points[..i].contains(n) {
            return Err(format!("n_points: {n} listed twice"));
        }
    }
    Ok(n_points)
}

impl Experiment {
    /// Read and validate an experiment file; scenario paths are relative to its directory.
    pub fn load(path: &Path) -> Result<Self, ExperimentError> {
        let text = std::fs::read_to_string(path).map_err(|error| ExperimentError::Read {
            path: path.to_owned(),
            error,
        })?;
        Self::parse(&text, path.parent().unwrap_or(Path::new(".")), path)
    }

    pub fn parse(text: &str, base: &Path, path: &Path) -> Result<Self, ExperimentError> {
        let invalid = |message: String| ExperimentError::Invalid {
            path: path.to_owned(),
            message,
        };
        let file: ExperimentFile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        keys::check_chunk("name", &file.name).map_err(|e| invalid(e.to_string()))?;
        if !(1..=1_000_000).contains(&file.episodes) {
            return Err(invalid(format!(
                "episodes must be 1..=1000000, got {}",
                file.episodes
            )));
        }
        let modes = parse_modes(&file.modes).map_err(invalid)?;
        if !(file.lease_s.is_finite() && file.lease_s >= 1.0) {
            return Err(invalid(format!(
                "lease_s must be >= 1, got {}",
                file.lease_s
            )));
        }
        if !(file.corrector_timeout_s.is_finite() && file.corrector_timeout_s > 0.0) {
            return Err(invalid(format!(
                "corrector_timeout_s must be > 0, got {}",
                file.corrector_timeout_s
            )));
        }
        let overrides = serde_json::to_value(&file.corrector)
            .map_err(|e| invalid(format!("corrector: {e}")))?;
        if file.scenarios.is_empty() {
            return Err(invalid("scenarios: give at least one".into()));
        }
        let mut scenarios: Vec<Scenario> = Vec::new();
        for entry in &file.scenarios {
            let s = resolve_scenario(entry, base).map_err(invalid)?;
            if scenarios.iter().any(|o| o.name == s.name) {
                return Err(invalid(format!(
                    "scenarios: two scenarios are named {:?}",
                    s.name
                )));
            }
            scenarios.push(s);
        }
        let params = resolve_params(&scenarios, &overrides).map_err(invalid)?;
        let n_points = parse_n_points(file.n_points, &params).map_err(invalid)?;
        let policy = file
            .policy
            .as_deref()
            .map(|spec| resolve_policy(spec, base))
            .transpose()
            .map_err(invalid)?;
        Ok(Self {
            name: file.name,
            episodes: file.episodes,
            seed: file.seed,
            modes,
            scenarios,
            n_points,
            lease_s: file.lease_s,
            corrector_timeout_s: file.corrector_timeout_s,
            params,
            policy,
        })
    }

    /// The resolved parameters of a scenario's robot, as jobs carry them.
    pub fn corrector_params(&self, robot: &str) -> Option<CorrectorParams> {
        self.params
            .get(robot)
            .and_then(|p| ikq_wire::params_to_proto(p).ok())
    }

    /// The results' cells, in the file's order.
    pub fn cells(&self) -> Vec<CellKey> {
        let mut cells = Vec::new();
        for s in &self.scenarios {
            for &mode in &self.modes {
                let ns: Vec<Option<u32>> = match mode {
                    Mode::IkinqpRl => self.n_points.iter().copied().map(Some).collect(),
                    _ => vec![None],
                };
                for n in ns {
                    cells.push(CellKey {
                        scenario: s.name.clone(),
                        mode,
                        n_points: n,
                    });
                }
            }
        }
        cells
    }

    /// Every episode job, cell by cell. Episode i of every cell uses seed `seed + i`, so the
    /// conditions see the same start states, and the results match `ikq-rollout --seed`.
    pub fn jobs(&self, run: &str) -> Vec<(CellKey, JobSpec)> {
        let mut jobs = Vec::new();
        for cell in self.cells() {
            let Some(scenario) = self.scenarios.iter().find(|s| s.name == cell.scenario) else {
                continue;
            };
            let mode = cell.mode;
            for episode in 0..self.episodes {
                let job_id = match cell.n_points {
                    Some(n) => format!("{}--{}--n{n}--e{episode}", cell.scenario, cell.mode),
                    None => format!("{}--{}--e{episode}", cell.scenario, cell.mode),
                };
                let spec = JobSpec {
                    run: run.to_owned(),
                    job_id,
                    scenario_name: scenario.name.clone(),
                    scenario_toml: scenario.toml.clone(),
                    mode: mode as i32,
                    n_points: cell.n_points.unwrap_or(0),
                    episode,
                    seed: self.seed + u64::from(episode),
                    params: self.corrector_params(&scenario.robot),
                    corrector_timeout_s: self.corrector_timeout_s,
                };
                jobs.push((cell.clone(), spec));
            }
        }
        jobs
    }
}

/// A shipped name, or a path (relative to the experiment file) to a scenario TOML.
fn resolve_scenario(entry: &str, base: &Path) -> Result<Scenario, String> {
    let (toml_text, source) = match SHIPPED_SCENARIOS.iter().find(|(n, _)| *n == entry) {
        Some((_, text)) => ((*text).to_owned(), format!("shipped {entry}")),
        None if entry.ends_with(".toml") || entry.contains('/') => {
            let path = base.join(entry);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| format!("scenario {entry:?}: cannot read {}: {e}", path.display()))?;
            (text, path.display().to_string())
        }
        None => {
            let names: Vec<&str> = SHIPPED_SCENARIOS.iter().map(|(n, _)| *n).collect();
            return Err(format!(
                "scenario {entry:?}: not a shipped name ({}) nor a .toml path",
                names.join(", ")
            ));
        }
    };
    let doc: toml::Table =
        toml::from_str(&toml_text).map_err(|e| format!("scenario {entry:?}: {e}"))?;
    let name = doc
        .get("name")
        .and_then(toml::Value::as_str)
        .ok_or_else(|| format!("scenario {entry:?}: no `name`"))?;
    keys::check_chunk("scenario name", name).map_err(|e| format!("scenario {entry:?}: {e}"))?;
    let robots = ikinqp::model::shipped_names();
    let robot = match doc.get("robot") {
        None => default_robot(),
        Some(toml::Value::String(r)) if robots.contains(&r.as_str()) => r.as_str(),
        Some(other) => {
            let mut shown = other.to_string();
            if let Some((i, _)) = shown.char_indices().nth(40) {
                shown.truncate(i);
                shown.push_str("...");
            }
            return Err(format!(
                "scenario {entry:?}: robot: expected one of {robots:?}, got {shown}"
            ));
        }
    };
    Ok(Scenario {
        name: name.to_owned(),
        robot: robot.to_owned(),
        toml: toml_text,
        source,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Experiment, ExperimentError> {
        Experiment::parse(text, Path::new("."), Path::new("test.toml"))
    }

    #[test]
    fn the_issue_example_expands_to_every_cell() {
        let e = parse(
            r#"name = "table1"
episodes = 3
seed = 10
modes = ["baseline", "ikinqp-rl"]
scenarios = ["middle", "partial-block", "far-away"]
n_points = 7
"#,
        )
        .unwrap();
        assert_eq!(e.cells().len(), 6);
        let jobs = e.jobs("r");
        assert_eq!(jobs.len(), 18);
        let ids: std::collections::HashSet<_> = jobs.iter().map(|(_, j)| &j.job_id).collect();
        assert_eq!(ids.len(), 18, "job ids are unique");
        assert_eq!(jobs[2].1.seed, 12);
        assert!(
            jobs.iter()
                .all(|(_, j)| keys::trace("r", &j.job_id).is_ok())
        );
    }

    /// Each job carries its own scenario robot's defaults (with the file's overrides); a
    /// robot nobody ships is refused naming the field.
    #[test]
    fn each_scenario_runs_with_its_robot_s_parameters() {
        let e = parse(
            "name = \"two\"\nepisodes = 1\nmodes = [\"ikinqp-rl\"]\nscenarios = [\"middle\", \"panda-middle\"]\n[corrector]\nbuffer_m = 0.02\n",
        )
        .unwrap();
        assert_eq!(e.params.keys().collect::<Vec<_>>(), ["kinova3", "panda"]);
        for (_, job) in e.jobs("r") {
            let robot = if job.scenario_name.starts_with("panda") {
                "panda"
            } else {
                "kinova3"
            };
            let mut expected = robot_defaults(robot).unwrap();
            expected.buffer_m = 0.02;
            assert_eq!(
                job.params,
                Some(ikq_wire::params_to_proto(&expected).unwrap())
            );
        }
        let dir = std::env::temp_dir().join(format!("ikq-robot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("baxter.toml"),
            "name = \"j\"\nrobot = \"baxter\"\n",
        )
        .unwrap();
        let e = Experiment::parse(
            "name = \"x\"\nepisodes = 1\nscenarios = [\"baxter.toml\"]\n",
            &dir,
            Path::new("x.toml"),
        )
        .unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(e.to_string().contains("robot: expected one of"), "{e}");
    }

    #[test]
    fn n_points_is_bounded_by_the_points_of_one_correction() {
        // t1_s / dt_s + 1 points: 21 at t1_s = 1.0, 6 at 0.25 (dt_s = 0.05).
        let with = |t1: f64, n: &str| {
            parse(&format!(
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\nn_points = {n}\n\
                 [corrector]\nt1_s = {t1}\n"
            ))
        };
        assert_eq!(with(1.0, "[12, 21]").unwrap().n_points, [12, 21]);
        assert!(with(1.0, "22").is_err());
        let e = with(0.25, "11").unwrap_err().to_string();
        assert!(e.contains("n_points[0] must be 1..=6"), "{e}");
        assert_eq!(with(0.25, "6").unwrap().n_points, [6]);
    }

    #[test]
    fn a_sweep_gives_one_cell_per_n_and_one_baseline() {
        let e = parse(
            "name = \"sweep\"\nepisodes = 2\nscenarios = [\"middle\"]\nn_points = [4, 5, 11]\n",
        )
        .unwrap();
        let cells = e.cells();
        assert_eq!(cells.len(), 4);
        assert_eq!(cells[0].n_points, None);
        assert_eq!(cells[3].n_points, Some(11));
    }

    #[test]
    fn the_shipped_experiment_files_are_valid() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
        let table1 = Experiment::load(&dir.join("table1.toml")).unwrap();
        assert_eq!((table1.episodes, table1.cells().len()), (100, 6));
        let kinova = table1.corrector_params("kinova3").unwrap();
        assert_eq!(kinova.tracking_model.as_deref(), Some("pd"));
        let panda = Experiment::load(&dir.join("table1-panda.toml")).unwrap();
        assert_eq!(panda.params.keys().collect::<Vec<_>>(), ["panda"]);
        assert!(
            panda
                .jobs("r")
                .iter()
                .all(|(_, j)| j.params == panda.corrector_params("panda"))
        );
        let sweep = Experiment::load(&dir.join("n-sweep.toml")).unwrap();
        assert_eq!(sweep.n_points, (1..=11).collect::<Vec<_>>());
        // Every experiment file (the scenario files they name live in experiments/scenarios/).
        for f in std::fs::read_dir(&dir).unwrap() {
            let path = f.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                Experiment::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
        }
    }

    #[test]
    fn a_policy_is_a_module_factory_or_a_file_made_absolute() {
        for (spec, factory) in [
            ("examples.random_policy:make", true),
            ("m:f", true),
            ("_a.b2:_c", true),
            ("policy.npz", false),
            ("a/b:c", false),
            ("a:b:c", false),
            ("2a:b", false),
            ("a.:b", false),
            ("a:", false),
        ] {
            assert_eq!(is_factory(spec), factory, "{spec}");
        }
        let e =
            parse("name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\npolicy = \"my.pkg:make\"")
                .unwrap();
        assert_eq!(e.policy.as_deref(), Some("my.pkg:make"));
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let resolved = resolve_policy("Cargo.toml", dir).unwrap();
        assert!(Path::new(&resolved).is_absolute() && resolved.ends_with("Cargo.toml"));
        assert_eq!(
            parse("name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]")
                .unwrap()
                .policy,
            None
        );
    }

    #[test]
    fn bad_files_name_the_problem() {
        let cases = [
            (
                "name = \"a/b\"\nepisodes = 1\nscenarios = [\"middle\"]",
                "name",
            ),
            (
                "name = \"x\"\nepisodes = 0\nscenarios = [\"middle\"]",
                "episodes",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"nowhere\"]",
                "not a shipped name",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\nmodes = [\"x\"]",
                "unknown mode",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\nn_points = 12",
                "n_points",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\nfoo = 1",
                "unknown field",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\n[corrector]\ndt_s = -1",
                "corrector",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\", \"middle\"]",
                "two scenarios",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\npolicy = \"nowhere.npz\"",
                "policy \"nowhere.npz\": no such file",
            ),
            (
                "name = \"x\"\nepisodes = 1\nscenarios = [\"middle\"]\npolicy = \"a b:c\"",
                "not a module:factory",
            ),
        ];
        for (text, needle) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
    }
}
