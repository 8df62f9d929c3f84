//! Simulated evaluation workers: what one simulating worker asks of the services, without the
//! simulator, so the number of workers can be stepped up until a service saturates.
//!
//! One simulated worker, closed loop like the real one (`ikq_sim.corrected`): its world is
//! published to the registry at the start of every episode; then, until the episode ends, it
//! "simulates" for the time the executed points take, sends one correction (to one alive
//! corrector in turn, as `ikq_sim.remote.Replicas` does) and waits for the answer, and publishes
//! a trace sample per simulated step. The defaults are measured on this machine (docs/system.md,
//! "Capacity"): 2 points of 0.01 s simulator wall time each per correction, 200-step episodes.
//!
//! This module holds the pure parts: the request mix, the per-step statistics and the
//! saturation rule.

use serde::Serialize;

/// What one simulated worker does, per correction and per episode.
#[derive(Debug, Clone, Copy)]
pub struct Mix {
    /// Simulator wall time between two corrections (the executed points' steps).
    pub sim_s_per_correction: f64,
    /// Simulator steps per correction (each publishes a trace sample).
    pub steps_per_correction: u32,
    /// Simulator steps per episode (a scene publication starts each).
    pub steps_per_episode: u32,
    /// A correction not answered in this time counts as a timeout (the real arm holds).
    pub timeout_s: f64,
}

/// One correction or scene publication as a simulated worker saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Answered with a reply, after this many seconds.
    Answered(f64),
    /// Answered with an error reply (the service refused it), with its `ErrorCode`.
    Refused(i32),
    /// No answer within the timeout.
    TimedOut,
}

/// The outcomes of one step (a number of simulated workers for some seconds).
#[derive(Debug, Default, Clone)]
pub struct Tally {
    pub corrections: Vec<Outcome>,
    pub scene_updates: Vec<Outcome>,
    pub traces: u64,
}

impl Tally {
    pub fn merge(&mut self, other: Tally) {
        self.corrections.extend(other.corrections);
        self.scene_updates.extend(other.scene_updates);
        self.traces += other.traces;
    }
}

/// A row of the capacity table.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StepReport {
    pub workers: usize,
    pub seconds: f64,
    pub corrections_per_s: f64,
    pub corrections_per_worker_per_s: f64,
    pub correction_p50_ms: f64,
    pub correction_p99_ms: f64,
    pub correction_timeouts: usize,
    pub correction_refusals: usize,
    /// Refusals by `ikq.v1.ErrorCode` (e.g. 5 = UNAVAILABLE: busy or past the deadline).
    pub refused_by_code: std::collections::BTreeMap<i32, usize>,
    pub scene_updates_per_s: f64,
    pub scene_update_p99_ms: f64,
    pub traces_per_s: f64,
}

/// The `q`-th percentile of unsorted `values` (ikq_common's one definition).
pub fn percentile(values: &[f64], q: f64) -> f64 {
    ikq_common::stats::percentile(&ikq_common::stats::sorted(values), q)
}

fn latencies_ms(outcomes: &[Outcome]) -> Vec<f64> {
    outcomes
        .iter()
        .filter_map(|o| match o {
            Outcome::Answered(s) => Some(1e3 * s),
            _ => None,
        })
        .collect()
}

/// The step's row from its tally.
pub fn report(workers: usize, seconds: f64, t: &Tally) -> StepReport {
    let answered = latencies_ms(&t.corrections);
    let scenes = latencies_ms(&t.scene_updates);
    let timeouts = t
        .corrections
        .iter()
        .filter(|&&x| x == Outcome::TimedOut)
        .count();
    let mut refused_by_code = std::collections::BTreeMap::new();
    for o in &t.corrections {
        if let Outcome::Refused(code) = o {
            *refused_by_code.entry(*code).or_insert(0) += 1;
        }
    }
    let per_s = answered.len() as f64 / seconds;
    StepReport {
        workers,
        seconds,
        corrections_per_s: per_s,
        corrections_per_worker_per_s: per_s / workers.max(1) as f64,
        correction_p50_ms: percentile(&answered, 50.0),
        correction_p99_ms: percentile(&answered, 99.0),
        correction_timeouts: timeouts,
        correction_refusals: refused_by_code.values().sum(),
        refused_by_code,
        scene_updates_per_s: scenes.len() as f64 / seconds,
        scene_update_p99_ms: percentile(&scenes, 99.0),
        traces_per_s: t.traces as f64 / seconds,
    }
}

/// Saturated: each worker gets less than `keep` (e.g. 0.9) of the corrections per second one
/// worker alone got, or more than 1 % of its corrections time out or are refused (the arm
/// would hold).
pub fn saturated(alone: &StepReport, step: &StepReport, keep: f64) -> bool {
    let asked = step.corrections_per_s * step.seconds
        + (step.correction_timeouts + step.correction_refusals) as f64;
    let failed = (step.correction_timeouts + step.correction_refusals) as f64;
    step.corrections_per_worker_per_s < keep * alone.corrections_per_worker_per_s
        || failed > 0.01 * asked.max(1.0)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tally(latencies_s: &[f64], timeouts: usize) -> Tally {
        let mut corrections: Vec<Outcome> =
            latencies_s.iter().map(|&s| Outcome::Answered(s)).collect();
        corrections.extend(std::iter::repeat_n(Outcome::TimedOut, timeouts));
        Tally {
            corrections,
            scene_updates: vec![Outcome::Answered(0.002), Outcome::Refused(5)],
            traces: 40,
        }
    }

    #[test]
    fn a_report_counts_answers_failures_and_rates() {
        let mut t = tally(&[0.001, 0.002, 0.003, 0.004], 1);
        t.corrections.push(Outcome::Refused(5));
        let r = report(2, 2.0, &t);
        assert_eq!(r.corrections_per_s, 2.0);
        assert_eq!(r.corrections_per_worker_per_s, 1.0);
        assert_eq!(r.correction_p50_ms, 2.5); // interpolated, as numpy
        assert!((r.correction_p99_ms - 3.97).abs() < 1e-9);
        assert_eq!((r.correction_timeouts, r.correction_refusals), (1, 1));
        assert_eq!(r.refused_by_code.get(&5), Some(&1));
        assert_eq!((r.scene_updates_per_s, r.traces_per_s), (0.5, 20.0));
        assert!(percentile(&[], 50.0).is_nan());
    }

    #[test]
    fn saturation_is_a_falling_per_worker_rate_or_failing_corrections() {
        let alone = report(1, 1.0, &tally(&[0.001; 40], 0));
        let fine = report(4, 1.0, &tally(&[0.001; 150], 0));
        let slow = report(4, 1.0, &tally(&[0.001; 120], 0));
        let failing = report(4, 1.0, &tally(&[0.001; 150], 3));
        assert!(!saturated(&alone, &fine, 0.9));
        assert!(saturated(&alone, &slow, 0.9));
        assert!(saturated(&alone, &failing, 0.9));
    }
}
