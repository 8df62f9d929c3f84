//! The JSON form of a correction, as `ikq-corrector solve` reads and writes it and the Python
//! module `ikinqp` answers it: the request (scene, joint vectors, parameter overrides), its
//! checks (shapes, the work budget), the reply, and the parameter document. Pure: the caller
//! times the solve.

use serde::{Deserialize, Serialize};

use crate::{Correction, Corrector, JointVector, Params, Point, Request, SceneRecord};

/// The JSON request as sent by a user or a worker.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    #[serde(default)]
    pub scene: SceneRecord,
    pub q0_rad: Vec<f64>,
    pub qd0_rad_s: Vec<f64>,
    /// A joint target; or, instead, `eef_target`.
    #[serde(default)]
    pub q1_rad: Vec<f64>,
    /// A pose of the end effector, instead of `q1_rad` (docs/corrector.md, task-space
    /// proposals).
    #[serde(default)]
    pub eef_target: Option<crate::pose::EefTarget>,
    #[serde(default)]
    pub q_last_safe_rad: Option<Vec<f64>>,
    /// Overrides of the robot's default parameters (`ikq-corrector params`); absent keys keep
    /// the default, a key given twice is refused.
    #[serde(default, deserialize_with = "unique_keys")]
    pub params: Option<serde_json::Value>,
}

/// The JSON reply: `status` is ok | truncated | failsafe | rejected.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveReply {
    pub status: String,
    pub points: Vec<Point>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_distance_m: Option<f64>,
    pub solve_time_us: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<crate::Target>,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub closest_pair: String,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub stopped_by: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corrected_steps: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver_steps: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shrinks: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_steps: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift_m_per_rad: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pose_error: Option<crate::pose::PoseResidual>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl SolveReply {
    pub fn rejected(error: impl Into<String>) -> Self {
        Self {
            status: "rejected".into(),
            points: Vec::new(),
            min_distance_m: None,
            solve_time_us: 0.0,
            target: None,
            closest_pair: String::new(),
            stopped_by: String::new(),
            corrected_steps: None,
            solver_steps: None,
            shrinks: None,
            held_steps: None,
            drift_m_per_rad: None,
            pose_error: None,
            error: Some(error.into()),
        }
    }

    pub fn from_correction(c: Correction, solve_time_us: f64) -> Self {
        let status = serde_json::to_value(c.status)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        Self {
            status,
            points: c.points,
            min_distance_m: Some(c.min_distance_m),
            solve_time_us,
            target: Some(c.target),
            closest_pair: c.closest_pair,
            stopped_by: c.stopped_by,
            corrected_steps: Some(c.corrected_steps),
            solver_steps: Some(c.solver_steps),
            shrinks: Some(c.shrinks),
            held_steps: Some(c.held_steps),
            drift_m_per_rad: Some(c.drift_m_per_rad.to_vec()),
            pose_error: c.pose_error,
            error: None,
        }
    }

    pub fn is_rejected(&self) -> bool {
        self.status == "rejected"
    }
}

/// A JSON value in which no object has a key twice (serde_json keeps the last of a repeated
/// key; the derived request types refuse one: so does this).
struct Unique(serde_json::Value);

impl<'de> Deserialize<'de> for Unique {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(UniqueVisitor).map(Unique)
    }
}

struct UniqueVisitor;

impl<'de> serde::de::Visitor<'de> for UniqueVisitor {
    type Value = serde_json::Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_i64<E>(self, v: i64) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_u64<E>(self, v: u64) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_str<E>(self, v: &str) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_string<E>(self, v: String) -> Result<Self::Value, E> {
        Ok(v.into())
    }
    fn visit_unit<E>(self) -> Result<Self::Value, E> {
        Ok(serde_json::Value::Null)
    }
    fn visit_none<E>(self) -> Result<Self::Value, E> {
        Ok(serde_json::Value::Null)
    }
    fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        Unique::deserialize(d).map(|u| u.0)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::new();
        while let Some(Unique(v)) = a.next_element()? {
            out.push(v);
        }
        Ok(out.into())
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<Self::Value, A::Error> {
        let mut out = serde_json::Map::new();
        while let Some(key) = a.next_key::<String>()? {
            let Unique(v) = a.next_value()?;
            if out.contains_key(&key) {
                return Err(serde::de::Error::custom(format!(
                    "duplicate field `{}`",
                    key.chars().take(32).collect::<String>()
                )));
            }
            out.insert(key, v);
        }
        Ok(out.into())
    }
}

fn unique_keys<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<serde_json::Value>, D::Error> {
    Option::<Unique>::deserialize(d).map(|u| u.map(|u| u.0))
}

/// Parse JSON text, refusing an object with a key given twice.
pub fn parse_unique(text: &str) -> Result<serde_json::Value, String> {
    serde_json::from_str::<Unique>(text)
        .map(|u| u.0)
        .map_err(|e| e.to_string())
}

/// A joint vector from a list, refused (naming `name`) unless it has N values.
pub fn joints<const N: usize>(name: &str, v: &[f64]) -> Result<JointVector<N>, String> {
    if v.len() != N {
        return Err(format!(
            "invalid {name}: expected {N} values, got {}",
            v.len()
        ));
    }
    Ok(JointVector::<N>::from_column_slice(v))
}

/// Parse and validate a JSON request into the library's request; parameters not given are the
/// robot's defaults (`corrector.default_params()`).
pub fn parse_request<const N: usize>(
    corrector: &Corrector<N>,
    json: &str,
) -> Result<Request<N>, String> {
    to_request(corrector, &read_request(json)?)
}

/// Decode a JSON request; an error names the field where it was found (`scene.obstacles[0]
/// .center_m: expected 3 values`), where serde_json alone says only a line and column.
pub fn read_request(json: &str) -> Result<SolveRequest, String> {
    let mut de = serde_json::Deserializer::from_str(json);
    let raw: SolveRequest = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // a fixed-size array with more values ends as "trailing characters" inside it
        let known = !(path == "." || path.contains('?'));
        let why = if inner.to_string().starts_with("trailing characters") && known {
            "too many values".to_owned()
        } else {
            inner.to_string()
        };
        if !known {
            format!("invalid request JSON: {why}")
        } else {
            format!("invalid {path}: {why}")
        }
    })?;
    de.end().map_err(|e| format!("invalid request JSON: {e}"))?;
    Ok(raw)
}

/// Validate a decoded request (lengths, finiteness, obstacles, params).
pub fn to_request<const N: usize>(
    corrector: &Corrector<N>,
    raw: &SolveRequest,
) -> Result<Request<N>, String> {
    let base = corrector.default_params();
    let params = match &raw.params {
        None => base,
        Some(overrides) => Params::with_overrides(&base, overrides).map_err(|e| e.to_string())?,
    };
    let obstacles = (raw.scene.typed().and_then(|s| s.to_shapes())).map_err(|e| e.to_string())?;
    let req = Request {
        q0: joints("q0_rad", &raw.q0_rad)?,
        qd0: joints("qd0_rad_s", &raw.qd0_rad_s)?,
        proposal: crate::pose::proposal_of(&raw.q1_rad, raw.eef_target.as_ref())
            .map_err(|e| e.to_string())?,
        q_last_safe: raw
            .q_last_safe_rad
            .as_deref()
            .map(|v| joints("q_last_safe_rad", v))
            .transpose()?,
        obstacles: obstacles.into(),
        params,
    };
    Ok(req)
}

/// The default bound on one request's work (`Corrector::work_units`): 256 obstacles at the
/// default 10 steps and 4 halvings are about 170 000 units; a 200-step request with many
/// obstacles and 10 halvings is refused.
pub const MAX_WORK_UNITS: u64 = 1_000_000;

/// Refuse a request whose work exceeds `max_units` (SEC-3), naming what to lower; else its
/// work units.
pub fn check_work<const N: usize>(
    corrector: &Corrector<N>,
    req: &Request<N>,
    max_units: u64,
) -> Result<u64, (&'static str, String)> {
    let units = corrector.work_units(req);
    if units <= max_units {
        return Ok(units);
    }
    Err((
        "params",
        format!(
            "the request needs {units} work units (steps {} x attempts {} x pairs for {} obstacles), more than the {max_units} allowed; lower t1_s/dt_s, max_shrinks or the obstacle count",
            req.params.steps(),
            req.params.max_shrinks + 1,
            req.obstacles.len()
        ),
    ))
}

/// This robot's defaults and the allowed range of every parameter, as `ikq-corrector params`
/// prints them.
pub fn params_document<const N: usize>(corrector: &Corrector<N>) -> serde_json::Value {
    serde_json::json!({
        "defaults": corrector.default_params(),
        "ranges": crate::params::FIELDS,
        "also": {
            "steps": format!("t1_s / dt_s is a whole number in 1..={}", crate::params::MAX_STEPS),
            "influence_m": "> buffer_m + linearization_margin_m + tracking_margin_m",
            "tracking_model": ["velocity", "pd"],
            "obstacles": format!("at most {}; half-extents in (0, {}] m, centres in [-{}, {}] m", crate::scene::MAX_OBSTACLES, crate::scene::MAX_HALF_EXTENT_M, crate::scene::MAX_ABS_CENTER_M, crate::scene::MAX_ABS_CENTER_M),
            "q_rad": format!("|q| <= {} rad; q0 within the joint range +- {} rad", crate::correct::MAX_ABS_JOINT_RAD, crate::correct::START_LIMIT_TOLERANCE_RAD),
            "qd0_rad_s": format!("|qd0| <= {} x the joint's velocity limit", crate::correct::START_VELOCITY_FACTOR),
            "work_units": format!("(steps + 1) x (max_shrinks + 1) x pairs <= {MAX_WORK_UNITS} (serve: max_work_units)"),
        },
    })
}

/// Every link's world pose and every collision capsule at q, as `ikq-corrector fk` prints them.
pub fn fk_document<const N: usize>(
    corrector: &Corrector<N>,
    q: &JointVector<N>,
) -> serde_json::Value {
    let model = corrector.model();
    let frames = crate::kinematics::forward(model, q);
    let links: Vec<_> = model
        .link_names
        .iter()
        .zip(&frames)
        .map(|(name, f)| {
            let r = f.rotation.quaternion();
            serde_json::json!({"name": name, "position_m": f.translation.vector.as_slice(),
                               "quat_wxyz": [r.w, r.i, r.j, r.k]})
        })
        .collect();
    let shapes: Vec<_> = model
        .shapes
        .iter()
        .zip(corrector.world_shapes(&frames))
        .map(|(s, c)| {
            serde_json::json!({"link": model.link_names[s.link], "kind": "capsule",
                               "a_m": c.a.coords.as_slice(), "b_m": c.b.coords.as_slice(),
                               "radius_m": c.radius})
        })
        .collect();
    serde_json::json!({"links": links, "shapes": shapes})
}

/// Parse `--q-rad q1,...,qN`.
pub fn parse_joint_list<const N: usize>(s: &str) -> Result<JointVector<N>, String> {
    let values: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|e| format!("invalid --q-rad value {x:?}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(format!("invalid --q-rad[{i}]: must be finite"));
    }
    joints("--q-rad", &values)
}
