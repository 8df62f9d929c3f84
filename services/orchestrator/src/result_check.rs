//! What a worker's result must be before it counts: its episode agrees with its job, every
//! number is inside its range, it agrees with itself, and its text and `software` map are
//! bounded. Pure functions of the result and its job ([`crate::jobs`] calls them).

use std::collections::HashMap;

use ikq_proto::{EpisodeResult, ErrorCode, JobSpec, Mode};

/// Largest result (bytes): an episode's latencies for every step fit many times over.
pub const MAX_RESULT_BYTES: usize = 256 * 1024;
/// Bounds on a result's `software` map (names and values in bytes).
pub const MAX_SOFTWARE_ENTRIES: usize = 32;
pub const MAX_SOFTWARE_NAME_BYTES: usize = 64;
pub const MAX_SOFTWARE_VALUE_BYTES: usize = 128;
/// Longest text field of a result (bytes of UTF-8).
pub const MAX_TEXT_BYTES: usize = 256;
/// Largest time a result may report (s, or ms for the latency lists).
const MAX_TIME: f64 = 1e6;

type Checked = Result<(), ikq_proto::Error>;

pub(crate) fn invalid(field: &str, message: String) -> ikq_proto::Error {
    ikq_proto::Error::new(ErrorCode::InvalidArgument, field, message)
}

/// A result's `software` map within its bounds, or the reason it is not.
pub fn check_software(software: &HashMap<String, String>) -> Checked {
    if software.len() > MAX_SOFTWARE_ENTRIES {
        return Err(invalid(
            "software",
            format!(
                "at most {MAX_SOFTWARE_ENTRIES} entries, got {}",
                software.len()
            ),
        ));
    }
    for (name, version) in software {
        if name.is_empty()
            || name.len() > MAX_SOFTWARE_NAME_BYTES
            || version.len() > MAX_SOFTWARE_VALUE_BYTES
        {
            return Err(invalid(
                "software",
                format!(
                    "names take 1-{MAX_SOFTWARE_NAME_BYTES} bytes and versions at most \
                     {MAX_SOFTWARE_VALUE_BYTES}; got {} and {}",
                    name.len(),
                    version.len()
                ),
            ));
        }
    }
    Ok(())
}

/// Check a result against its job: the same episode and seed, and every number in range.
pub fn check_result(spec: &JobSpec, e: &EpisodeResult, max_steps: u32) -> Checked {
    if e.episode != spec.episode || e.seed != spec.seed {
        return Err(invalid(
            "episode",
            format!(
                "job {:?} is episode {} seed {}, the result says episode {} seed {}",
                spec.job_id, spec.episode, spec.seed, e.episode, e.seed
            ),
        ));
    }
    check_counts(e, max_steps)?;
    check_outcome(e)?;
    check_times(e)?;
    check_mode(spec, e)?;
    check_text(e)
}

fn within(field: &str, v: f64, lo: f64, hi: f64) -> Checked {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(
            &format!("episode.{field}"),
            format!("must be in [{lo}, {hi}], got {v}"),
        ))
    }
}

fn at_most(field: &str, v: u32, hi: u32) -> Checked {
    if v <= hi {
        Ok(())
    } else {
        Err(invalid(
            &format!("episode.{field}"),
            format!("must be at most {hi}, got {v}"),
        ))
    }
}

fn contradiction(field: &str, why: &str) -> Checked {
    Err(invalid(&format!("episode.{field}"), why.into()))
}

/// Step and call counters: at least one step, at most `max_steps`; what happens once per step
/// at most once per step, what happens once per call at most once per call.
fn check_counts(e: &EpisodeResult, max_steps: u32) -> Checked {
    if e.steps == 0 {
        return Err(invalid(
            "episode.steps",
            "an episode has at least one step".into(),
        ));
    }
    at_most("steps", e.steps, max_steps)?;
    for (f, v) in [
        ("uncorrected_steps", e.uncorrected_steps),
        ("corrector_calls", e.corrector_calls),
        ("stalled_steps", e.stalled_steps),
        ("detours_started", e.detours_started),
        ("detour_steps", e.detour_steps),
    ] {
        at_most(f, v, e.steps)?;
    }
    at_most("detours_completed", e.detours_completed, e.detours_started)?;
    for (f, v) in [
        ("interventions", e.interventions),
        ("failsafe", e.failsafe),
        ("truncated", e.truncated),
        ("held", e.held),
        ("evading", e.evading),
        ("unverified", e.unverified),
        ("off_plan_stops", e.off_plan_stops),
        ("scene_change_stops", e.scene_change_stops),
    ] {
        at_most(f, v, e.corrector_calls)?;
    }
    Ok(())
}

/// Contact and success fields given exactly when they apply.
fn check_outcome(e: &EpisodeResult) -> Checked {
    if let Some(v) = e.first_contact_arm_speed_rad_s {
        within("first_contact_arm_speed_rad_s", v, 0.0, 1e3)?;
    }
    if e.collided != e.first_contact_arm_speed_rad_s.is_some() {
        return Err(invalid(
            "episode.first_contact_arm_speed_rad_s",
            "must be given exactly when the episode collided".into(),
        ));
    }
    if let Some(t) = e.time_to_goal_s {
        within("time_to_goal_s", t, 0.0, e.sim_s)?;
    }
    if e.success_any_step != e.time_to_goal_s.is_some() {
        return Err(invalid(
            "episode.time_to_goal_s",
            "must be given exactly when success_any_step is true".into(),
        ));
    }
    if e.success && !e.success_any_step {
        return Err(invalid(
            "episode.success_any_step",
            "false for an episode that succeeded at its end".into(),
        ));
    }
    Ok(())
}

/// A list of at most `most` finite, non-negative times (ms), or the first that is not; too
/// long a list is "<len> <noun> <most> <per>".
fn times_ms(field: &str, v: &[f32], most: u32, (noun, per): (&str, &str)) -> Checked {
    if v.len() > most as usize {
        return Err(invalid(
            &format!("episode.{field}"),
            format!("{} {noun} {most} {per}", v.len()),
        ));
    }
    match v
        .iter()
        .position(|t| !(t.is_finite() && *t >= 0.0 && f64::from(*t) <= MAX_TIME))
    {
        Some(i) => Err(invalid(
            &format!("episode.{field}[{i}]"),
            "must be a finite, non-negative time".into(),
        )),
        None => Ok(()),
    }
}

/// Latencies, durations and distances inside their ranges.
fn check_times(e: &EpisodeResult) -> Checked {
    times_ms(
        "corrector_latency_ms",
        &e.corrector_latency_ms,
        e.corrector_calls,
        ("latencies for", "calls"),
    )?;
    times_ms(
        "detour_decision_ms",
        &e.detour_decision_ms,
        e.steps,
        ("detour decisions in", "steps"),
    )?;
    within("min_distance_m", e.min_distance_m, -10.0, 1000.0)?;
    within("sim_s", e.sim_s, 0.0, MAX_TIME)?;
    within("wall_s", e.wall_s, 0.0, MAX_TIME)?;
    within("corrector_wait_s", e.corrector_wait_s, 0.0, MAX_TIME)?;
    // NaN is the workers' "no contact".
    if e.collided || !e.first_contact_time_s.is_nan() {
        within(
            "first_contact_time_s",
            e.first_contact_time_s,
            0.0,
            MAX_TIME,
        )?;
    }
    Ok(())
}

/// A result must agree with itself and with its job's mode.
fn check_mode(spec: &JobSpec, e: &EpisodeResult) -> Checked {
    if e.min_distance_m < 0.0 && !e.collided {
        return contradiction(
            "min_distance_m",
            "a penetration (distance < 0) is a contact, but collided is false",
        );
    }
    if e.collided && e.first_contact.is_empty() {
        return contradiction(
            "first_contact",
            "a collided episode names its first contact",
        );
    }
    let mode = spec.mode;
    if mode == Mode::Baseline as i32 && e.corrector_calls > 0 {
        return contradiction("corrector_calls", "a baseline episode makes no corrections");
    }
    if mode == Mode::Shield as i32 && e.corrector_calls != e.steps {
        return contradiction(
            "corrector_calls",
            "a shielded episode asks the shield at every step",
        );
    }
    if mode == Mode::IkinqpRl as i32 && e.corrector_calls == 0 {
        return contradiction(
            "corrector_calls",
            "a corrected episode asks the corrector at least once",
        );
    }
    if mode != Mode::IkinqpRl as i32 && (e.detours_started > 0 || !e.detour_decision_ms.is_empty())
    {
        return contradiction("detours_started", "only a corrected episode takes detours");
    }
    Ok(())
}

/// Names of contacts and pairs of bounded length.
fn check_text(e: &EpisodeResult) -> Checked {
    for (f, v) in [
        ("first_contact", &e.first_contact),
        ("first_contact_kind", &e.first_contact_kind),
        ("min_distance_pair", &e.min_distance_pair),
    ] {
        if v.len() > MAX_TEXT_BYTES {
            return Err(invalid(
                &format!("episode.{f}"),
                format!("{} characters is too long", v.len()),
            ));
        }
    }
    Ok(())
}
