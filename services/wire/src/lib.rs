//! Between the `ikq.v1` messages and the corrector library's types; every check names the
//! offending field and ends in a typed `INVALID_ARGUMENT` error. The corrector, the registry
//! and the orchestrator all convert here, so a message means the same thing to each of them.

use ikinqp::scene::{Obstacle, ObstacleRecord};
use ikinqp::{Correction, JointVector, Params};
use ikq_proto::{CorrectionReply, CorrectionStatus, CorrectorParams, ErrorCode, Target};

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ikq_proto::Error {
    ikq_proto::Error::invalid(field, message)
}

fn from_lib(e: ikinqp::Error) -> ikq_proto::Error {
    match e {
        ikinqp::Error::Invalid { field, reason } => invalid(field, reason),
        other => ikq_proto::Error::new(ErrorCode::Internal, "", other.to_string()),
    }
}

fn fixed<const N: usize>(field: &str, v: &[f64]) -> Result<[f64; N], ikq_proto::Error> {
    let arr: [f64; N] = v
        .try_into()
        .map_err(|_| invalid(field, format!("expected {N} values, got {}", v.len())))?;
    if let Some(i) = arr.iter().position(|x| !x.is_finite()) {
        return Err(invalid(format!("{field}[{i}]"), "must be finite"));
    }
    Ok(arr)
}

/// N finite joint values (the arm's joint count).
pub fn joints<const N: usize>(field: &str, v: &[f64]) -> Result<JointVector<N>, ikq_proto::Error> {
    fixed::<N>(field, v).map(|a| JointVector::<N>::from_column_slice(&a))
}

/// A request's proposal: `q1_rad` or `eef_target`, exactly one (errors name the field).
pub fn proposal_from_proto<const N: usize>(
    req: &ikq_proto::CorrectionRequest,
) -> Result<ikinqp::pose::Proposal<N>, ikq_proto::Error> {
    let target = req.eef_target.as_ref().map(|t| ikinqp::pose::EefTarget {
        frame: t.frame.clone(),
        delta: t.delta,
        position_m: t.position_m.clone(),
        rotation_rad: t.rotation_rad.clone(),
    });
    ikinqp::pose::proposal_of(&req.q1_rad, target.as_ref()).map_err(from_lib)
}

/// A message obstacle as the library's, every field checked (errors name `<field>.<name>`).
/// The message is the library's flat record ([`ObstacleRecord`]): its empty fields are the
/// record's absent ones, so a field of the other kind is refused by the library, naming it.
pub fn obstacle_from_proto(
    field: &str,
    o: &ikq_proto::Obstacle,
) -> Result<Obstacle, ikq_proto::Error> {
    fn present<const N: usize>(
        field: String,
        v: &[f64],
    ) -> Result<Option<[f64; N]>, ikq_proto::Error> {
        if v.is_empty() {
            Ok(None)
        } else {
            fixed(&field, v).map(Some)
        }
    }
    let record = ObstacleRecord {
        id: o.id.clone(),
        kind: if o.kind.is_empty() { "box" } else { &o.kind }.to_owned(),
        center_m: present(format!("{field}.center_m"), &o.center_m)?,
        half_extents_m: present(format!("{field}.half_extents_m"), &o.half_extents_m)?,
        quat_wxyz: present(format!("{field}.quat_wxyz"), &o.quat_wxyz)?,
        a_m: present(format!("{field}.a_m"), &o.a_m)?,
        b_m: present(format!("{field}.b_m"), &o.b_m)?,
        radius_m: (o.radius_m != 0.0).then_some(o.radius_m),
        velocity_m_s: present(format!("{field}.velocity_m_s"), &o.velocity_m_s)?,
        a_velocity_m_s: present(format!("{field}.a_velocity_m_s"), &o.a_velocity_m_s)?,
        b_velocity_m_s: present(format!("{field}.b_velocity_m_s"), &o.b_velocity_m_s)?,
        max_speed_m_s: o.max_speed_m_s,
        max_accel_m_s2: o.max_accel_m_s2,
    };
    let obstacle = record.typed(field).map_err(from_lib)?;
    obstacle.check(field).map_err(from_lib)?;
    Ok(obstacle)
}

pub fn obstacle_to_proto(o: &Obstacle) -> ikq_proto::Obstacle {
    let values = |v: Option<&[f64]>| v.map(<[f64]>::to_vec).unwrap_or_default();
    let r = ObstacleRecord::from(o.clone());
    ikq_proto::Obstacle {
        id: r.id,
        kind: r.kind,
        center_m: values(r.center_m.as_ref().map(|v| &v[..])),
        half_extents_m: values(r.half_extents_m.as_ref().map(|v| &v[..])),
        quat_wxyz: values(r.quat_wxyz.as_ref().map(|v| &v[..])),
        a_m: values(r.a_m.as_ref().map(|v| &v[..])),
        b_m: values(r.b_m.as_ref().map(|v| &v[..])),
        radius_m: r.radius_m.unwrap_or_default(),
        velocity_m_s: values(r.velocity_m_s.as_ref().map(|v| &v[..])),
        a_velocity_m_s: values(r.a_velocity_m_s.as_ref().map(|v| &v[..])),
        b_velocity_m_s: values(r.b_velocity_m_s.as_ref().map(|v| &v[..])),
        max_speed_m_s: r.max_speed_m_s,
        max_accel_m_s2: r.max_accel_m_s2,
    }
}

/// Validate a whole obstacle set (unique ids, positive sizes, unit quaternions, at most
/// `MAX_OBSTACLES`) and return the collision shapes.
pub fn validate(
    obstacles: &[Obstacle],
) -> Result<Vec<ikinqp::geometry::WorldShape>, ikq_proto::Error> {
    ikinqp::Scene {
        obstacles: obstacles.to_vec(),
    }
    .to_shapes()
    .map_err(from_lib)
}

/// `base` (the robot's defaults) with the message's overrides applied, validated. The message
/// and `Params` share their field names (both come from the library's one list), so the
/// conversion goes through their serde forms and names no field itself.
pub fn params_from_proto(
    p: Option<&CorrectorParams>,
    base: &Params,
) -> Result<Params, ikq_proto::Error> {
    let Some(p) = p else {
        base.validate().map_err(from_lib)?;
        return Ok(base.clone());
    };
    let mut overrides = serde_json::to_value(p)
        .map_err(|e| invalid("params", format!("cannot read the parameters: {e}")))?;
    if let serde_json::Value::Object(m) = &mut overrides {
        // Absent optional fields and empty repeated ones keep the default.
        m.retain(|_, v| !(v.is_null() || v.as_array().is_some_and(Vec::is_empty)));
    }
    Params::with_overrides(base, &overrides).map_err(from_lib)
}

/// Every parameter of `params` as the message (all fields set): what a job carries, so the
/// worker and the corrector use the very same values.
pub fn params_to_proto(params: &Params) -> Result<CorrectorParams, ikq_proto::Error> {
    serde_json::to_value(params)
        .and_then(serde_json::from_value)
        .map_err(|e| invalid("params", format!("cannot write the parameters: {e}")))
}

/// The library's correction as the reply message.
pub fn reply_from_correction(
    c: Correction,
    solve_time_us: f64,
    world: &str,
    scene_version: u64,
) -> CorrectionReply {
    let status = match c.status {
        ikinqp::Status::Ok => CorrectionStatus::Ok,
        ikinqp::Status::Truncated => CorrectionStatus::Truncated,
        ikinqp::Status::Failsafe => CorrectionStatus::Failsafe,
        ikinqp::Status::Evading => CorrectionStatus::Evading,
    };
    let target = match c.target {
        ikinqp::Target::Policy => Target::Policy,
        ikinqp::Target::LastSafe => Target::LastSafe,
        ikinqp::Target::PresetLeft => Target::PresetLeft,
        ikinqp::Target::PresetCenter => Target::PresetCenter,
        ikinqp::Target::PresetRight => Target::PresetRight,
        ikinqp::Target::Retreat => Target::Retreat,
        ikinqp::Target::Hold => Target::Hold,
    };
    CorrectionReply {
        status: status as i32,
        points: c
            .points
            .into_iter()
            .map(|p| ikq_proto::TrajectoryPoint {
                t_s: p.t_s,
                q_rad: p.q_rad.to_vec(),
                qd_rad_s: p.qd_rad_s.to_vec(),
                min_distance_m: p.min_distance_m,
                setpoint_rad: p.setpoint_rad.to_vec(),
            })
            .collect(),
        min_distance_m: c.min_distance_m,
        solve_time_us,
        target: target as i32,
        closest_pair: c.closest_pair,
        stopped_by: c.stopped_by,
        corrected_steps: c.corrected_steps,
        solver_steps: c.solver_steps,
        shrinks: c.shrinks,
        held_steps: c.held_steps,
        drift_m_per_rad: c.drift_m_per_rad.to_vec(),
        pose_error: c.pose_error.map(|e| ikq_proto::PoseResidual {
            position_m: e.position_m,
            orientation_rad: e.orientation_rad,
            reached: e.reached,
        }),
        world: world.to_owned(),
        scene_version,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn wrong_lengths_and_nan_name_the_field() {
        let e = joints::<7>("q0_rad", &[0.0; 6]).unwrap_err();
        assert_eq!(e.field, "q0_rad");
        let mut q = [0.0; 7];
        q[3] = f64::NAN;
        assert_eq!(joints::<7>("q0_rad", &q).unwrap_err().field, "q0_rad[3]");
        let o = ikq_proto::Obstacle {
            id: "red".into(),
            center_m: vec![0.0; 3],
            half_extents_m: vec![0.1, 0.0, 0.1],
            ..Default::default()
        };
        let e = obstacle_from_proto("upsert[0]", &o).unwrap_err();
        assert_eq!(e.code, ErrorCode::InvalidArgument as i32);
        assert_eq!(e.field, "upsert[0].half_extents_m[1]", "{e}");
        let huge = ikq_proto::Obstacle {
            half_extents_m: vec![1e154, 0.1, 0.1],
            ..o
        };
        let e = obstacle_from_proto("upsert[0]", &huge).unwrap_err();
        assert_eq!(e.field, "upsert[0].half_extents_m[0]", "{e}");
    }

    /// Both kinds come back from the library as they were sent (a box's missing quaternion as
    /// the identity it means).
    /// SAFE-14 (c) at the registry: a velocity above the obstacle's own declared bound, or a
    /// bound on an obstacle that does not move, is refused where it enters.
    #[test]
    fn an_obstacle_faster_than_its_own_bound_is_refused() {
        let fast = ikq_proto::Obstacle {
            id: "cart".into(),
            center_m: vec![-0.2, 0.0, 0.9],
            half_extents_m: vec![0.05, 0.05, 0.05],
            velocity_m_s: vec![0.0, -3.0, 0.0],
            max_speed_m_s: Some(2.0),
            ..Default::default()
        };
        let e = obstacle_from_proto("upsert[0]", &fast).unwrap_err();
        assert_eq!(e.field, "upsert[0].velocity_m_s", "{e}");
        let still = ikq_proto::Obstacle {
            velocity_m_s: vec![],
            ..fast
        };
        let e = obstacle_from_proto("upsert[0]", &still).unwrap_err();
        assert_eq!(e.field, "upsert[0].max_speed_m_s", "{e}");
    }

    #[test]
    fn obstacles_round_trip_through_the_library() {
        let forearm = ikq_proto::Obstacle {
            id: "forearm".into(),
            kind: "capsule".into(),
            a_m: vec![-0.3, 0.2, 1.0],
            b_m: vec![-0.1, 0.2, 1.05],
            radius_m: 0.04,
            ..Default::default()
        };
        let block = ikq_proto::Obstacle {
            id: "red".into(),
            kind: "box".into(),
            center_m: vec![-0.2, 0.0, 0.9],
            half_extents_m: vec![0.05, 0.06, 0.1],
            quat_wxyz: vec![1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let hand = ikq_proto::Obstacle {
            a_velocity_m_s: vec![0.3, 0.0, 0.0],
            b_velocity_m_s: vec![0.25, 0.1, 0.0],
            ..forearm.clone()
        };
        let cart = ikq_proto::Obstacle {
            velocity_m_s: vec![0.0, -0.2, 0.0],
            ..block.clone()
        };
        let bounded = ikq_proto::Obstacle {
            max_speed_m_s: Some(0.45),
            max_accel_m_s2: Some(3.0),
            ..hand.clone()
        };
        for o in [forearm, block, hand, cart, bounded] {
            let back = obstacle_to_proto(&obstacle_from_proto("o", &o).unwrap());
            assert_eq!(back, o);
        }
    }

    #[test]
    fn params_overrides_apply_and_are_validated() {
        let p = CorrectorParams {
            buffer_m: Some(0.02),
            ..Default::default()
        };
        let base = Params::default();
        assert_eq!(params_from_proto(Some(&p), &base).unwrap().buffer_m, 0.02);
        let bad = CorrectorParams {
            dt_s: Some(-1.0),
            ..Default::default()
        };
        assert!(params_from_proto(Some(&bad), &base).is_err());
        assert_eq!(params_from_proto(None, &base).unwrap(), Params::default());
        let pd = CorrectorParams {
            tracking_model: Some("pd".into()),
            ..Default::default()
        };
        assert_eq!(
            params_from_proto(Some(&pd), &base).unwrap().tracking_model,
            ikinqp::params::TrackingModel::Pd
        );
        let unknown = CorrectorParams {
            tracking_model: Some("magic".into()),
            ..Default::default()
        };
        let e = params_from_proto(Some(&unknown), &base).unwrap_err();
        assert!(e.message.contains("valid"), "{e}");
        // Every parameter survives the trip through the message.
        let all = Params {
            buffer_m: 0.021,
            qd1_rad_s: vec![0.1; 7],
            interpolate: false,
            max_shrinks: 7,
            tracking_model: ikinqp::params::TrackingModel::Pd,
            ..Params::default()
        };
        let msg = params_to_proto(&all).unwrap();
        assert_eq!(params_from_proto(Some(&msg), &base).unwrap(), all);
    }
}
