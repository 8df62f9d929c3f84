//! Results: `summary.json` (`ikq.v1.RunSummary` of report.proto: one cell per scenario × mode
//! (× n)), `episodes.csv` (one row per counted episode) and `table.md` (shaped like the paper's
//! Table I).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use ikq_common::stats::{percentile, wilson95};
use ikq_proto::{CorrectorParams, FailedJob, Mode, RunSummary};

use crate::experiment::{CellKey, Experiment};
use crate::jobs::{Failure, Finished};
use crate::provenance::SCHEMA_VERSION;

/// One cell's summary (`ikq.v1.CellSummary`, report.proto).
pub use ikq_proto::CellSummary as Cell;

/// Below this speed of its fastest joint (rad/s) the arm counts as at rest at a contact.
pub const ARM_AT_REST_RAD_S: f64 = 0.05;

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// The Wilson 95 % interval of `k` in `n`, as the schema's list.
fn ci95(k: u64, n: u64) -> Vec<f64> {
    wilson95(k as usize, n as usize).to_vec()
}

/// `a / b`, NaN when `b` is 0.
fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

pub fn cell(key: &CellKey, results: &[&Finished]) -> Cell {
    let eps: Vec<_> = results.iter().map(|r| &r.episode).collect();
    let n = eps.len() as u64;
    let count =
        |f: fn(&ikq_proto::EpisodeResult) -> bool| eps.iter().filter(|e| f(e)).count() as u64;
    let collisions = count(|e| e.collided);
    let collisions_arm_moving = count(|e| {
        e.collided
            && e.first_contact_arm_speed_rad_s
                .is_none_or(|v| v >= ARM_AT_REST_RAD_S)
    });
    let successes = count(|e| e.success);
    let successes_any_step = count(|e| e.success_any_step);
    let goal_terminations = count(|e| e.goal_terminated);
    let sorted = |v: Vec<f64>| {
        let mut v = v;
        v.sort_by(f64::total_cmp);
        v
    };
    let lat = sorted(
        eps.iter()
            .flat_map(|e| e.corrector_latency_ms.iter().map(|&x| f64::from(x)))
            .collect(),
    );
    let wall: f64 = eps.iter().map(|e| e.wall_s).sum();
    let mut cell = Cell {
        scenario: key.scenario.clone(),
        mode: key.mode as i32,
        n_points: key.n_points,
        episodes: n,
        collisions,
        collision_rate: ratio(collisions, n),
        collision_rate_ci95: ci95(collisions, n),
        collisions_arm_moving,
        collision_arm_moving_rate_ci95: ci95(collisions_arm_moving, n),
        successes,
        success_rate: ratio(successes, n),
        success_rate_ci95: ci95(successes, n),
        successes_any_step,
        success_any_step_rate: ratio(successes_any_step, n),
        success_any_step_rate_ci95: ci95(successes_any_step, n),
        goal_terminations,
        goal_termination_rate: ratio(goal_terminations, n),
        goal_termination_rate_ci95: ci95(goal_terminations, n),
        min_distance_m: eps
            .iter()
            .map(|e| e.min_distance_m)
            .fold(f64::NAN, f64::min),
        mean_episode_s: mean(eps.iter().map(|e| e.wall_s)),
        mean_sim_s: mean(eps.iter().map(|e| e.sim_s)),
        corrector_p50_ms: percentile(&lat, 50.0),
        corrector_p99_ms: percentile(&lat, 99.0),
        corrector_wait_share: if wall > 0.0 {
            eps.iter().map(|e| e.corrector_wait_s).sum::<f64>() / wall
        } else {
            f64::NAN
        },
        median_time_to_goal_s: percentile(
            &sorted(eps.iter().filter_map(|e| e.time_to_goal_s).collect()),
            50.0,
        ),
        episodes_with_detour: count(|e| e.detours_started > 0),
        detour_decision_p99_ms: percentile(
            &sorted(
                eps.iter()
                    .flat_map(|e| e.detour_decision_ms.iter().map(|&v| f64::from(v)))
                    .collect(),
            ),
            99.0,
        ),
        ..Cell::default()
    };
    for e in &eps {
        ikq_proto::columns::add_episode_counters(&mut cell, e);
    }
    cell
}

/// Every cell of the experiment, in its order (cells without results have 0 episodes).
pub fn cells(experiment: &Experiment, results: &[Finished]) -> Vec<Cell> {
    experiment
        .cells()
        .iter()
        .map(|key| {
            let mine: Vec<&Finished> = results.iter().filter(|r| &r.cell == key).collect();
            cell(key, &mine)
        })
        .collect()
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// The columns of `episodes.csv` that say which job an episode was: the rest are the
/// episode's own ([`ikq_proto::columns::EPISODE_COLUMNS`], generated from the message).
pub const JOB_COLUMNS: [&str; 5] = ["job_id", "scenario", "mode", "n_points", "worker"];

/// One row per counted episode, sorted by job id.
pub fn episodes_csv(results: &[Finished]) -> String {
    let mut rows: Vec<&Finished> = results.iter().collect();
    rows.sort_by(|a, b| (&a.cell, a.episode.episode).cmp(&(&b.cell, b.episode.episode)));
    let header: Vec<&str> = JOB_COLUMNS
        .iter()
        .chain(ikq_proto::columns::EPISODE_COLUMNS)
        .copied()
        .collect();
    let mut out = header.join(",") + "\n";
    for r in rows {
        let job = [
            r.job_id.clone(),
            r.cell.scenario.clone(),
            r.cell.mode.to_string(),
            r.cell.n_points.map(|n| n.to_string()).unwrap_or_default(),
            r.worker.clone(),
        ];
        let values: Vec<String> = job
            .into_iter()
            .chain(ikq_proto::columns::episode_values(&r.episode))
            .map(|v| csv_field(&v))
            .collect();
        let _ = writeln!(out, "{}", values.join(","));
    }
    out
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.0}", 100.0 * x)
    } else {
        "—".into()
    }
}

/// A rate with its 95 % interval: `34 [25–44]`.
fn pct_ci(x: f64, ci: &[f64]) -> String {
    if let (true, [low, high]) = (x.is_finite(), ci) {
        format!("{} [{}–{}]", pct(x), pct(*low), pct(*high))
    } else {
        "—".into()
    }
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

/// The paper's Table I: a row per condition (and n), baseline beside iKinQP-RL.
pub fn table_md(experiment: &Experiment, cells: &[Cell]) -> String {
    let mut out = String::from(
        "| condition | n | baseline collision % [95 % CI] | iKinQP-RL collision % [95 % CI] \
| iKinQP-RL task success % [95 % CI] | success at any step % | ended at the goal % \
| closest distance (m) | corrector p50 / p99 (ms) | episodes | iKinQP-RL episodes with a detour \
(detours followed to the end / started) |\n\
|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in &experiment.scenarios {
        let base = cells
            .iter()
            .find(|c| c.scenario == s.name && c.mode() == Mode::Baseline);
        let corrected: Vec<&Cell> = cells
            .iter()
            .filter(|c| c.scenario == s.name && c.mode() == Mode::IkinqpRl)
            .collect();
        let rows: Vec<Option<&Cell>> = if corrected.is_empty() {
            vec![None]
        } else {
            corrected.into_iter().map(Some).collect()
        };
        for c in rows {
            let episodes = [base.map(|b| b.episodes), c.map(|c| c.episodes)]
                .iter()
                .flatten()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(" / ");
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                s.name,
                c.and_then(|c| c.n_points)
                    .map(|n| n.to_string())
                    .unwrap_or("—".into()),
                base.map_or("—".into(), |b| pct_ci(
                    b.collision_rate,
                    &b.collision_rate_ci95
                )),
                c.map_or("—".into(), |c| pct_ci(
                    c.collision_rate,
                    &c.collision_rate_ci95
                )),
                c.map_or("—".into(), |c| pct_ci(
                    c.success_rate,
                    &c.success_rate_ci95
                )),
                c.map_or("—".into(), |c| pct_ci(
                    c.success_any_step_rate,
                    &c.success_any_step_rate_ci95
                )),
                c.map_or("—".into(), |c| pct_ci(
                    c.goal_termination_rate,
                    &c.goal_termination_rate_ci95
                )),
                c.or(base).map_or("—".into(), |c| num(c.min_distance_m, 4)),
                c.map_or("—".into(), |c| format!(
                    "{} / {}",
                    num(c.corrector_p50_ms, 2),
                    num(c.corrector_p99_ms, 2)
                )),
                episodes,
                c.map_or("—".into(), detours),
            );
        }
    }
    if cells.iter().any(|c| c.mode() == Mode::Shield) {
        out.push('\n');
        out.push_str(&modes_md(cells));
    }
    out
}

/// A corrected cell's detours: the episodes with one, and how many were followed to the end.
fn detours(c: &Cell) -> String {
    format!(
        "{} ({} / {})",
        c.episodes_with_detour, c.detours_completed, c.detours_started
    )
}

/// Every cell side by side, for experiments with a mode the paper did not have (the shield):
/// collisions (all, and those with the arm moving at the first contact), task success, when
/// the goal was first reached, the closest distance and the decision's time.
pub fn modes_md(cells: &[Cell]) -> String {
    let mut out = String::from(
        "| condition | mode | collision % [95 % CI] | with the arm moving % [95 % CI] \
| task success % [95 % CI] | success at any step % | median time to goal (s) \
| closest distance (m) | decision p50 / p99 (ms) | episodes |\n\
|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for c in cells {
        let n = c.episodes;
        let mode = match c.n_points {
            Some(k) => format!("{} (n = {k})", c.mode()),
            None => c.mode().to_string(),
        };
        let _ = writeln!(
            out,
            "| {} | {mode} | {} | {} | {} | {} | {} | {} | {} | {n} |",
            c.scenario,
            pct_ci(c.collision_rate, &c.collision_rate_ci95),
            pct_ci(
                ratio(c.collisions_arm_moving, n),
                &c.collision_arm_moving_rate_ci95
            ),
            pct_ci(c.success_rate, &c.success_rate_ci95),
            pct_ci(c.success_any_step_rate, &c.success_any_step_rate_ci95),
            num(c.median_time_to_goal_s, 2),
            num(c.min_distance_m, 4),
            if c.mode() == Mode::Baseline {
                "—".into()
            } else {
                format!(
                    "{} / {}",
                    num(c.corrector_p50_ms, 2),
                    num(c.corrector_p99_ms, 2)
                )
            },
        );
    }
    out
}

/// How the run went, besides its results (`ikq.v1.RunStats`).
pub use ikq_proto::RunStats;

/// The jobs that failed every attempt, under the table: counted in no cell, so a cell with
/// fewer episodes than the experiment's says why. Empty when none failed.
pub fn failures_md(failures: &[Failure]) -> String {
    let Some(first) = failures.first() else {
        return String::new();
    };
    format!(
        "\n{} job(s) failed every attempt and are counted in no cell (summary.json `failed_jobs`); the first, {}: {}\n",
        failures.len(),
        first.job_id,
        first.errors.last().map_or("", String::as_str)
    )
}

/// Write `text` to `path` atomically and durably (`ikq_common::durable::write_atomic`).
pub fn write_atomic(path: &Path, text: &str) -> anyhow::Result<()> {
    ikq_common::durable::write_atomic(path, text.as_bytes())
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// Write `episodes.csv`, `table.md` and, last, `summary.json` into `out`, each atomically.
pub fn write(
    out: &Path,
    experiment: &Experiment,
    results: &[Finished],
    failures: &[Failure],
    stats: &RunStats,
    provenance: &ikq_proto::Provenance,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(out)?;
    let cells = cells(experiment, results);
    let by_robot = experiment
        .params
        .keys()
        .map(|robot| {
            let params = experiment.corrector_params(robot).ok_or_else(|| {
                anyhow::anyhow!("{robot}'s corrector parameters have no ikq.v1 form")
            })?;
            Ok((robot.clone(), params))
        })
        .collect::<anyhow::Result<BTreeMap<String, CorrectorParams>>>()?;
    let mut table = table_md(experiment, &cells);
    let summary = RunSummary {
        schema_version: SCHEMA_VERSION,
        experiment: experiment.name.clone(),
        episodes_per_cell: experiment.episodes,
        seed: experiment.seed,
        corrector_params: by_robot.get(&experiment.scenarios[0].robot).cloned(),
        corrector_params_by_robot: by_robot,
        run: Some(stats.clone()),
        provenance: Some(provenance.clone()),
        failed_jobs: failures
            .iter()
            .map(|f| FailedJob {
                job_id: f.job_id.clone(),
                errors: f.errors.clone(),
            })
            .collect(),
        cells,
    };
    write_atomic(&out.join("episodes.csv"), &episodes_csv(results))?;
    table.push_str(&failures_md(failures));
    write_atomic(&out.join("table.md"), &table)?;
    write_atomic(
        &out.join("summary.json"),
        &(serde_json::to_string_pretty(&summary)? + "\n"),
    )?;
    Ok(table)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Issue 34: a job that failed every attempt is said under the table, with its reason.
    #[test]
    fn failed_jobs_are_said_under_the_table() {
        assert_eq!(failures_md(&[]), "");
        let failed = Failure {
            job_id: "far--ikinqp-rl--n2--e3".into(),
            scenario: "far".into(),
            errors: vec!["EpisodeNotRun: every one of its 200 corrections was refused".into()],
        };
        let text = failures_md(&[failed]);
        assert!(text.contains("1 job(s) failed every attempt"), "{text}");
        assert!(
            text.contains("far--ikinqp-rl--n2--e3: EpisodeNotRun: every one"),
            "{text}"
        );
    }

    /// Every scalar field of the message is a column, generated from its descriptor: the
    /// columns of an earlier run (before they were generated) are all still there, with their
    /// values, and the lists are not.
    #[test]
    fn episodes_csv_has_a_column_per_scalar_field_of_the_message() {
        let finished = Finished {
            cell: CellKey {
                scenario: "a,b".into(),
                mode: Mode::IkinqpRl,
                n_points: Some(2),
            },
            job_id: "j".into(),
            worker: "w".into(),
            episode: ikq_proto::EpisodeResult {
                episode: 3,
                seed: 7,
                first_contact_time_s: f64::NAN,
                min_distance_m: 0.25,
                time_to_goal_s: Some(1.5),
                detour_steps: 4,
                corrector_latency_ms: vec![1.0],
                ..Default::default()
            },
        };
        let text = episodes_csv(&[finished]);
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let row = lines.next().unwrap();
        let stamp_20261223 = "job_id,scenario,mode,n_points,episode,seed,worker,collided,\
            first_contact,first_contact_kind,first_contact_time_s,success,min_distance_m,\
            min_distance_pair,steps,sim_s,wall_s,corrector_calls,corrector_wait_s,interventions,\
            failsafe,truncated,held,uncorrected_steps,success_any_step,goal_terminated,evading,\
            unverified,time_to_goal_s,first_contact_arm_speed_rad_s,stalled_steps,\
            detours_started,detours_completed,detour_steps";
        let added_since = ["off_plan_stops", "scene_change_stops"];
        let mut expected: Vec<&str> = stamp_20261223.split(',').chain(added_since).collect();
        let mut got = header.clone();
        expected.sort_unstable();
        got.sort_unstable();
        assert_eq!(
            got, expected,
            "the lists (corrector_latency_ms, ...) are no columns"
        );
        let value = |name: &str| {
            let i = header.iter().position(|h| *h == name).unwrap();
            // the scenario's quoted comma is the only one inside a field here
            let fields: Vec<String> = row
                .replacen("\"a,b\"", "a;b", 1)
                .split(',')
                .map(String::from)
                .collect();
            fields[i].clone()
        };
        assert_eq!(value("scenario"), "a;b");
        assert_eq!(value("seed"), "7");
        assert_eq!(value("first_contact_time_s"), "NaN");
        assert_eq!(value("min_distance_m"), "0.25");
        assert_eq!(value("time_to_goal_s"), "1.5");
        assert_eq!(value("first_contact_arm_speed_rad_s"), "");
        assert_eq!(value("detour_steps"), "4");
        assert_eq!(value("worker"), "w");
    }

    #[test]
    fn a_cell_aggregates_its_episodes() {
        let key = CellKey {
            scenario: "middle".into(),
            mode: Mode::IkinqpRl,
            n_points: Some(7),
        };
        let f = |collided, success, d, lat: Vec<f32>| Finished {
            cell: key.clone(),
            job_id: "j".into(),
            worker: "w".into(),
            episode: ikq_proto::EpisodeResult {
                collided,
                success,
                min_distance_m: d,
                wall_s: 2.0,
                corrector_wait_s: 0.1,
                corrector_latency_ms: lat,
                ..Default::default()
            },
        };
        let mut a = f(false, true, 0.03, vec![1.0, 3.0]);
        a.episode.success_any_step = true;
        a.episode.goal_terminated = true;
        a.episode.time_to_goal_s = Some(1.5);
        a.episode.stalled_steps = 3;
        a.episode.detours_started = 2;
        a.episode.detours_completed = 1;
        a.episode.detour_decision_ms = vec![5.0, 15.0];
        let mut b = f(true, false, 0.01, vec![2.0]);
        b.episode.success_any_step = true; // reached, then lost again by the end
        b.episode.time_to_goal_s = Some(2.5);
        b.episode.first_contact_arm_speed_rad_s = Some(0.01); // hit at rest
        let c = cell(&key, &[&a, &b]);
        assert_eq!((c.collisions, c.collisions_arm_moving), (1, 0));
        assert_eq!(c.median_time_to_goal_s, 2.0);
        b.episode.first_contact_arm_speed_rad_s = Some(ARM_AT_REST_RAD_S);
        assert_eq!(cell(&key, &[&a, &b]).collisions_arm_moving, 1);
        let shield = Cell {
            mode: Mode::Shield as i32,
            n_points: None,
            ..c.clone()
        };
        let table = modes_md(&[c.clone(), shield]);
        assert!(
            table.contains("| middle | ikinqp-rl (n = 7) | 50 [9–91] | 0 [0–66] |"),
            "{table}"
        );
        assert!(table.contains("| middle | shield |"), "{table}");
        assert_eq!((c.episodes, c.collisions, c.successes), (2, 1, 1));
        assert_eq!((c.successes_any_step, c.goal_terminations), (2, 1));
        assert_eq!(c.success_any_step_rate, 1.0);
        assert_eq!(c.min_distance_m, 0.01);
        assert_eq!(c.corrector_p50_ms, 2.0);
        assert!((c.corrector_wait_share - 0.05).abs() < 1e-12);
        assert_eq!((c.stalled_steps, c.episodes_with_detour), (3, 1));
        assert!((c.detour_decision_p99_ms - 14.9).abs() < 1e-9);
        assert_eq!(detours(&c), "1 (1 / 2)");
    }

    /// A cell is written as report.proto says: the mode by its name, a NaN as null, and every
    /// count named as an episode's counter summed (generated, so a new counter needs no Rust).
    #[test]
    fn a_cell_is_written_as_the_schema_says() {
        let key = CellKey {
            scenario: "middle".into(),
            mode: Mode::IkinqpRl,
            n_points: Some(2),
        };
        let f = |stops, held| Finished {
            cell: key.clone(),
            job_id: "j".into(),
            worker: "w".into(),
            episode: ikq_proto::EpisodeResult {
                off_plan_stops: stops,
                held,
                corrector_calls: 10,
                ..Default::default()
            },
        };
        let c = cell(&key, &[&f(2, 1), &f(3, 0)]);
        assert_eq!((c.off_plan_stops, c.held, c.corrector_calls), (5, 1, 20));
        let json = serde_json::to_value(&c).unwrap();
        assert_eq!(json["mode"], "ikinqp-rl");
        assert_eq!(json["n_points"], 2);
        assert_eq!(json["median_time_to_goal_s"], serde_json::Value::Null);
        assert_eq!(json["success_rate_ci95"].as_array().unwrap().len(), 2);
        let baseline = Cell {
            mode: Mode::Baseline as i32,
            n_points: None,
            ..c
        };
        let json = serde_json::to_value(&baseline).unwrap();
        assert_eq!(
            (&json["mode"], &json["n_points"]),
            (&"baseline".into(), &serde_json::Value::Null)
        );
        let bad = Cell {
            mode: 99,
            ..baseline
        };
        assert!(
            serde_json::to_value(&bad).is_err(),
            "an unknown mode is no name"
        );
    }
}
