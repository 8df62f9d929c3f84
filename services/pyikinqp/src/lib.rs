//! `ikinqp._core`: the corrector library in-process for Python (PyO3). Thin: every answer is the
//! library's, and the JSON form is exactly `ikq-corrector solve`'s (`ikinqp::json`). The typed
//! Python API (numpy arrays, a `Correction` dataclass) is `python/ikinqp/__init__.py`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::Instant;

use ikinqp::geometry::WorldShape;
use ikinqp::json::{
    MAX_WORK_UNITS, SolveReply, check_work, fk_document, params_document, parse_request,
};
use ikinqp::pose::{EefTarget, proposal_of};
use ikinqp::qp::limits::controller_reach::ModelledController;
use ikinqp::{
    AnyCorrector, Correction, JointVector, Obstacle, ObstacleRecord, Params, Request, Shape,
    ShieldRequest, with_corrector,
};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyList, PyTuple};

fn invalid(message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(message.to_string())
}

/// A shipped model by name (default: the first), or a model directory (one `*.urdf`, one
/// `*.srdf`, one `*.scene.json` and its `*.cell.json`, as `ikq-export-model` writes them);
/// among the fixed bodies of the cell file `cell` instead of its own where given; without its
/// held tool where `tool` is false.
fn load_model(model: Option<&str>, cell: Option<&str>, tool: bool) -> Result<AnyCorrector, String> {
    let spec = model.unwrap_or(ikinqp::model::shipped_names()[0]);
    let mut files =
        ikinqp::model::ModelFiles::load(spec).map_err(|e| format!("invalid model: {e}"))?;
    if let Some(path) = cell {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("invalid cell: {path}: {e}"))?;
        files = files.with_cell(text);
    }
    AnyCorrector::from_files_with(&files, tool).map_err(|e| format!("invalid model: {e}"))
}

/// The numbers of a list or tuple of floats, read item by item without the generic sequence
/// protocol, or of a one-dimensional float64 array in the machine's byte order (any strides)
/// through the buffer protocol; any other sequence of numbers (an int, float32 or
/// other-endian array, a range) through PyO3's conversion, number by number.
fn floats(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    fn each<'py>(items: impl ExactSizeIterator<Item = Bound<'py, PyAny>>) -> PyResult<Vec<f64>> {
        let mut out = Vec::with_capacity(items.len());
        for item in items {
            out.push(item.extract::<f64>()?);
        }
        Ok(out)
    }
    let read = if let Ok(list) = v.downcast::<PyList>() {
        each(list.iter())
    } else if let Ok(tuple) = v.downcast::<PyTuple>() {
        each(tuple.iter())
    } else if let Ok(buffer) = PyBuffer::<f64>::get(v)
        && native_order(&buffer)
    {
        if buffer.dimensions() != 1 {
            return Err(invalid(format!(
                "invalid {name}: expected one value per joint, got shape {:?}",
                buffer.shape()
            )));
        }
        buffer.to_vec(v.py())
    } else if v.is_instance_of::<PyBytes>() || v.is_instance_of::<PyByteArray>() {
        return Err(invalid(format!(
            "invalid {name}: expected a sequence of numbers, got bytes"
        )));
    } else {
        v.extract::<Vec<f64>>()
    };
    read.map_err(|e| {
        invalid(format!(
            "invalid {name}: expected a sequence of numbers ({e})"
        ))
    })
}

/// Whether a buffer's numbers are in this machine's byte order: PyO3 takes a float64 buffer
/// of either order as f64 (`'>d'` reads as `'<d'`), so the order is checked here.
fn native_order(buffer: &PyBuffer<f64>) -> bool {
    let format = buffer.format().to_bytes();
    let foreign: &[u8] = if cfg!(target_endian = "little") {
        b">!"
    } else {
        b"<"
    };
    !format.first().is_some_and(|c| foreign.contains(c))
}

fn joints<const N: usize>(name: &str, v: &[f64]) -> PyResult<JointVector<N>> {
    ikinqp::json::joints(name, v).map_err(invalid)
}

/// Finite joint values, naming the first that is not.
fn finite_joints<const N: usize>(name: &str, v: &[f64]) -> PyResult<JointVector<N>> {
    let q: JointVector<N> = joints(name, v)?;
    match q.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid(format!("invalid {name}[{i}]: must be finite"))),
        None => Ok(q),
    }
}

/// A correction that panicked is an answer too: a rejection (SAFE-7), as the CLI gives.
fn guarded<const N: usize>(
    corrector: &ikinqp::Corrector<N>,
    req: &Request<N>,
) -> (Result<Correction, String>, f64) {
    let t0 = Instant::now();
    let out = catch_unwind(AssertUnwindSafe(|| corrector.correct(req)))
        .map_err(|_| "the corrector failed on this request".to_owned())
        .and_then(|r| r.map_err(|e| e.to_string()));
    (out, t0.elapsed().as_secs_f64() * 1e6)
}

/// A velocity, if the obstacle moves (m/s).
type Velocity = Option<[f64; 3]>;

/// A moving obstacle's declared bound (max_speed_m_s, max_accel_m_s2), if it declares one.
type DeclaredBound = Option<f64>;

/// One obstacle as the Python side passes it: a box (id, center_m, half_extents_m, quat_wxyz,
/// velocity_m_s, max_speed_m_s, max_accel_m_s2) or a capsule (id, a_m, b_m, radius_m,
/// a_velocity_m_s, b_velocity_m_s, max_speed_m_s, max_accel_m_s2).
#[derive(FromPyObject)]
enum ObstacleArgs {
    Box(
        String,
        [f64; 3],
        [f64; 3],
        [f64; 4],
        Velocity,
        DeclaredBound,
        DeclaredBound,
    ),
    Capsule(
        String,
        [f64; 3],
        [f64; 3],
        f64,
        Velocity,
        Velocity,
        DeclaredBound,
        DeclaredBound,
    ),
}

impl ObstacleArgs {
    /// The library's obstacle; a capsule's velocities go through its record, so one end's
    /// velocity without the other's is refused as the JSON form refuses it (errors name
    /// `<prefix>.field`).
    fn into_obstacle(self, prefix: &str) -> ikinqp::Result<Obstacle> {
        match self {
            Self::Box(id, center_m, half_extents_m, quat_wxyz, velocity_m_s, speed, accel) => {
                Ok(Obstacle {
                    max_speed_m_s: speed,
                    max_accel_m_s2: accel,
                    ..Obstacle::new(
                        &id,
                        Shape::Box {
                            center_m,
                            half_extents_m,
                            quat_wxyz: Some(quat_wxyz),
                            velocity_m_s,
                        },
                    )
                })
            }
            Self::Capsule(id, a_m, b_m, radius_m, va, vb, speed, accel) => ObstacleRecord {
                a_velocity_m_s: va,
                b_velocity_m_s: vb,
                max_speed_m_s: speed,
                max_accel_m_s2: accel,
                ..Obstacle::capsule(&id, a_m, b_m, radius_m).into()
            }
            .typed(prefix),
        }
    }
}

/// What `correct` returns, unpacked into a `Correction` by the Python side: status, target,
/// the number of points m, the numbers (f64 in the machine's byte order: t_s (m), q_rad
/// (m × N), qd_rad_s, setpoint_rad, each point's min distance (m), drift_m_per_rad (N); one
/// writable buffer that Python's arrays are views of), the minimum, the closest pair, what
/// stopped the trajectory early (or ""), the corrected, solver, shrinks and held steps (one
/// tuple), the solve time in µs, and for a pose proposal its residual (m, rad, reached; else
/// None). A flat tuple (nested ones cost more to make) as far as pyo3's 12 elements go.
type Raw<'py> = (
    &'static str,
    &'static str,
    usize,
    Bound<'py, PyByteArray>,
    f64,
    String,
    String,
    (u32, u32, u32, u32),
    f64,
    Option<(f64, f64, bool)>,
);

#[pyclass(frozen, module = "ikinqp._core")]
struct Corrector {
    inner: AnyCorrector,
    defaults: Params,
}

/// What `correct_json` answers, for a corrector of N joints.
fn correct_json<const N: usize>(c: &ikinqp::Corrector<N>, request: &str) -> SolveReply {
    let checked = parse_request(c, request).and_then(|r| {
        check_work(c, &r, MAX_WORK_UNITS)
            .map(|_| r)
            .map_err(|(field, why)| format!("invalid {field}: {why}"))
    });
    match checked {
        Err(e) => SolveReply::rejected(e),
        Ok(req) => match guarded(c, &req) {
            (Ok(out), us) => SolveReply::from_correction(out, us),
            (Err(e), _) => SolveReply::rejected(e),
        },
    }
}

/// The arrays of one correction (see [`Raw`]), for a corrector of N joints.
#[allow(clippy::too_many_arguments)]
fn correct_raw<'py, const N: usize>(
    py: Python<'py>,
    c: &ikinqp::Corrector<N>,
    q: [&[f64]; 3],
    eef_target: Option<&EefTarget>,
    q_last_safe: Option<&[f64]>,
    obstacles: Arc<[WorldShape]>,
    params: Params,
) -> PyResult<Raw<'py>> {
    let req = Request {
        q0: joints("q0_rad", q[0])?,
        qd0: joints("qd0_rad_s", q[1])?,
        proposal: proposal_of(q[2], eef_target).map_err(invalid)?,
        q_last_safe: q_last_safe
            .map(|v| joints("q_last_safe_rad", v))
            .transpose()?,
        obstacles,
        params,
    };
    check_work(c, &req, MAX_WORK_UNITS)
        .map_err(|(field, why)| invalid(format!("invalid {field}: {why}")))?;
    let (out, us) = py.detach(|| guarded(c, &req));
    let c = out.map_err(invalid)?;
    let m = c.points.len();
    // t_s (m), then each point's q_rad, qd_rad_s and setpoint_rad (m × N each), the points'
    // distances (m), the tube (N): gathered in one array, then copied into one buffer (writing
    // the buffer number by number was 40 % of the extension's cost outside the solve)
    let mut numbers = Vec::with_capacity(m * (3 * N + 2) + N);
    numbers.extend(c.points.iter().map(|p| p.t_s));
    let fields: [fn(&ikinqp::Point) -> &[f64]; 3] =
        [|p| &p.q_rad, |p| &p.qd_rad_s, |p| &p.setpoint_rad];
    for field in fields {
        c.points
            .iter()
            .for_each(|p| numbers.extend_from_slice(field(p)));
    }
    numbers.extend(c.points.iter().map(|p| p.min_distance_m));
    numbers.extend_from_slice(&c.drift_m_per_rad);
    let buffer = PyByteArray::new(py, bytemuck::cast_slice(&numbers));
    Ok((
        c.status.name(),
        c.target.name(),
        m,
        buffer,
        c.min_distance_m,
        c.closest_pair.clone(),
        c.stopped_by.clone(),
        (c.corrected_steps, c.solver_steps, c.shrinks, c.held_steps),
        us,
        c.pose_error
            .map(|e| (e.position_m, e.orientation_rad, e.reached)),
    ))
}

/// What `shield` returns: the action ("intended" or "brake"), the set-point to send, whether
/// its plan was verified, the plan's clearance bound (m), when it has the arm stopped (s), and
/// the decision's time in µs.
type ShieldRaw = (&'static str, Vec<f64>, bool, f64, f64, f64);

fn shield_raw<const N: usize>(
    py: Python<'_>,
    c: &ikinqp::Corrector<N>,
    q: [&[f64]; 3],
    obstacles: Arc<[WorldShape]>,
    params: Params,
) -> PyResult<ShieldRaw> {
    let req = ShieldRequest {
        q0: joints("q0_rad", q[0])?,
        qd0: joints("qd0_rad_s", q[1])?,
        setpoint: joints("setpoint_rad", q[2])?,
        obstacles,
        params,
    };
    let (out, us) = py.detach(|| {
        let t0 = Instant::now();
        let out = catch_unwind(AssertUnwindSafe(|| c.shield(&req)))
            .map_err(|_| "the shield failed on this request".to_owned())
            .and_then(|r| r.map_err(|e| e.to_string()));
        (out, t0.elapsed().as_secs_f64() * 1e6)
    });
    let d = out.map_err(invalid)?;
    Ok((
        d.action.name(),
        d.setpoint_rad.to_vec(),
        d.verified,
        d.clearance_bound_m,
        d.stop_time_s,
        us,
    ))
}

/// What `plan_detour` returns (see there).
type DetourRaw = (Option<Vec<f64>>, &'static str, u32, u32, f64, f64);

/// The arm's controller as the corrector models it: `step` imagines one control step.
#[pyclass(frozen, module = "ikinqp._core")]
struct Controller {
    model: ModelledController,
    dof: usize,
}

#[pymethods]
impl Controller {
    /// From joint positions q and velocities qd with the set-point q + offset, the positions
    /// and velocities a control step later.
    fn step(
        &self,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        setpoint_offset: &Bound<'_, PyAny>,
    ) -> PyResult<(Vec<f64>, Vec<f64>)> {
        let (q, qd, delta) = (
            floats("q_rad", q)?,
            floats("qd_rad_s", qd)?,
            floats("setpoint_offset_rad", setpoint_offset)?,
        );
        for (name, v) in [
            ("q_rad", &q),
            ("qd_rad_s", &qd),
            ("setpoint_offset_rad", &delta),
        ] {
            if v.len() != self.dof {
                return Err(invalid(format!(
                    "invalid {name}: expected {} values, got {}",
                    self.dof,
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(invalid(format!("invalid {name}[{i}]: must be finite")));
            }
        }
        Ok((0..self.dof)
            .map(|i| self.model.step(q[i], qd[i], delta[i]))
            .unzip())
    }
}

fn detour_raw<const N: usize>(
    py: Python<'_>,
    c: &ikinqp::Corrector<N>,
    q: [&[f64]; 2],
    tool_point_m: ikinqp::nalgebra::Vector3<f64>,
    obstacles: Arc<[WorldShape]>,
    params: Params,
) -> PyResult<DetourRaw> {
    let req = ikinqp::detour::DetourRequest {
        q0: finite_joints("q0_rad", q[0])?,
        goal: finite_joints("goal_rad", q[1])?,
        tool_point_m,
        obstacles,
        params,
    };
    let (out, us) = py.detach(|| {
        let t0 = Instant::now();
        let out = catch_unwind(AssertUnwindSafe(|| c.plan_detour(&req, &|| true)))
            .map_err(|_| "the planner failed on this request".to_owned())
            .and_then(|r| r.map_err(|e| e.to_string()));
        (out, t0.elapsed().as_secs_f64() * 1e6)
    });
    Ok(match out.map_err(invalid)? {
        Ok(d) => (
            Some(d.waypoints.iter().flat_map(|q| q.iter().copied()).collect()),
            "",
            d.iterations,
            d.checks,
            d.goal_moved_rad,
            us,
        ),
        Err(why) => (None, why.name(), 0, 0, 0.0, us),
    })
}

/// The obstacles as collision shapes, each checked as `ikinqp::Scene::to_shapes` checks them
/// (count, unique ids, every field; errors name `scene.obstacles[i].field`). The count is
/// checked before any obstacle is converted.
fn shapes(obstacles: &Bound<'_, PyAny>) -> PyResult<Arc<[WorldShape]>> {
    let count = obstacles
        .len()
        .map_err(|e| invalid(format!("invalid obstacles: expected a sequence ({e})")))?;
    if count > ikinqp::scene::MAX_OBSTACLES {
        return Err(invalid(format!(
            "invalid scene.obstacles: at most {} obstacles, got {count}",
            ikinqp::scene::MAX_OBSTACLES,
        )));
    }
    let mut each = Vec::with_capacity(count);
    for (i, item) in obstacles.try_iter()?.enumerate() {
        let args = item?.extract::<ObstacleArgs>()?;
        each.push(
            args.into_obstacle(&format!("scene.obstacles[{i}]"))
                .map_err(invalid)?,
        );
    }
    ikinqp::Scene { obstacles: each }
        .to_shapes()
        .map(Arc::from)
        .map_err(invalid)
}

/// Obstacles checked once and kept, for a scene that many corrections share.
#[pyclass(frozen, module = "ikinqp._core")]
struct Scene {
    shapes: Arc<[WorldShape]>,
}

#[pymethods]
impl Scene {
    #[new]
    fn new(obstacles: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self {
            shapes: shapes(obstacles)?,
        })
    }

    fn __len__(&self) -> usize {
        self.shapes.len()
    }
}

/// A call's obstacles: a prepared scene, or the obstacles themselves (a sequence).
#[derive(FromPyObject)]
enum Obstacles<'py> {
    Scene(PyRef<'py, Scene>),
    Each(Bound<'py, PyAny>),
}

impl Obstacles<'_> {
    fn shapes(self) -> PyResult<Arc<[WorldShape]>> {
        match self {
            Self::Scene(scene) => Ok(scene.shapes.clone()),
            Self::Each(each) => shapes(&each),
        }
    }
}

impl Corrector {
    fn params(&self, params_json: Option<&str>) -> PyResult<Params> {
        match params_json {
            None => Ok(self.defaults.clone()),
            Some(text) => {
                let overrides = ikinqp::json::parse_unique(text)
                    .map_err(|e| invalid(format!("invalid params: {e}")))?;
                Params::with_overrides(&self.defaults, &overrides).map_err(invalid)
            }
        }
    }
}

#[pymethods]
impl Corrector {
    #[new]
    #[pyo3(signature = (model = None, tool = true, cell = None))]
    fn new(model: Option<&str>, tool: bool, cell: Option<&str>) -> PyResult<Self> {
        let inner = load_model(model, cell, tool).map_err(invalid)?;
        let defaults = inner.default_params();
        Ok(Self { inner, defaults })
    }

    /// The arm's joint count (the model's).
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Exactly what `ikq-corrector solve` answers for this JSON request (`solve_time_us` aside).
    fn correct_json(&self, py: Python<'_>, request: &str) -> String {
        py.detach(|| {
            let reply = with_corrector!(&self.inner, c => correct_json(c, request));
            serde_json::to_string(&reply).unwrap_or_else(|e| {
                serde_json::to_string(&SolveReply::rejected(e.to_string())).unwrap_or_default()
            })
        })
    }

    /// One correction from arrays; errors are `ValueError`s naming the field. The proposal is
    /// q1 or, with q1 None, `eef_target_json` (`ikinqp::pose::EefTarget` as JSON).
    #[pyo3(signature = (q0, qd0, q1, obstacles, q_last_safe, params_json, eef_target_json = None))]
    #[allow(clippy::too_many_arguments)]
    fn correct<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        q1: Option<&Bound<'py, PyAny>>,
        obstacles: Obstacles<'py>,
        q_last_safe: Option<&Bound<'py, PyAny>>,
        params_json: Option<&str>,
        eef_target_json: Option<&str>,
    ) -> PyResult<Raw<'py>> {
        let (q0, qd0, q1) = (
            floats("q0_rad", q0)?,
            floats("qd0_rad_s", qd0)?,
            q1.map(|v| floats("q1_rad", v))
                .transpose()?
                .unwrap_or_default(),
        );
        let eef_target: Option<EefTarget> = eef_target_json
            .map(|t| {
                serde_json::from_str(t).map_err(|e| invalid(format!("invalid eef_target: {e}")))
            })
            .transpose()?;
        let q_last_safe = q_last_safe
            .map(|v| floats("q_last_safe_rad", v))
            .transpose()?;
        let obstacles = obstacles.shapes()?;
        let params = self.params(params_json)?;
        let q = [&q0[..], &qd0[..], &q1[..]];
        with_corrector!(&self.inner, c => {
            correct_raw(py, c, q, eef_target.as_ref(), q_last_safe.as_deref(), obstacles, params)
        })
    }

    /// One shield decision (`ikinqp::shield`); errors are `ValueError`s naming the field.
    #[pyo3(signature = (q0, qd0, setpoint, obstacles, params_json))]
    fn shield<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        setpoint: &Bound<'py, PyAny>,
        obstacles: Obstacles<'py>,
        params_json: Option<&str>,
    ) -> PyResult<ShieldRaw> {
        let (q0, qd0, setpoint) = (
            floats("q0_rad", q0)?,
            floats("qd0_rad_s", qd0)?,
            floats("setpoint_rad", setpoint)?,
        );
        let obstacles = obstacles.shapes()?;
        let params = self.params(params_json)?;
        let q = [&q0[..], &qd0[..], &setpoint[..]];
        with_corrector!(&self.inner, c => shield_raw(py, c, q, obstacles, params))
    }

    /// The exact clearance at q against the fixed environment and `obstacles`: the distance
    /// and the pair that sets it (e.g. `eef|red`).
    fn clearance(&self, q: &Bound<'_, PyAny>, obstacles: Obstacles<'_>) -> PyResult<(f64, String)> {
        let q = floats("q_rad", q)?;
        let shapes = obstacles.shapes()?;
        let influence_m = self.defaults.influence_m;
        with_corrector!(&self.inner, c => {
            let here = c.clearance(&finite_joints("q_rad", &q)?, &shapes, influence_m);
            Ok((here.min_distance_m, c.pair_name(here.min_pair, &shapes)))
        })
    }

    /// The obstacles as the corrector plans and checks step `step` against them
    /// (`ikinqp::motion::step_enclosures`), as JSON: a moving one by its enclosure over that
    /// step (a capsule with its radius grown; a box with `margin_m`, the rounded box), a fixed
    /// one as it is.
    #[pyo3(signature = (obstacles, step, params_json))]
    fn planned_against_json(
        &self,
        obstacles: Obstacles<'_>,
        step: usize,
        params_json: Option<&str>,
    ) -> PyResult<String> {
        let shapes = obstacles.shapes()?;
        let params = self.params(params_json)?;
        if step >= params.steps() {
            return Err(invalid(format!(
                "step: {step} is beyond the plan's {} steps",
                params.steps()
            )));
        }
        let planned = ikinqp::motion::step_enclosures(&shapes, &params, step);
        Ok(serde_json::Value::Array(planned.iter().map(shape_json).collect()).to_string())
    }

    /// A detour from `q0` to `goal` around the fixed environment and `obstacles`
    /// (`ikinqp::detour`): (waypoints as a flat list of len × dof values, or None when there is
    /// none, why not ("" when found), RRT iterations, clearance checks, how far the goal was
    /// moved (rad), time in µs).
    #[pyo3(signature = (q0, goal, tool_point_m, obstacles, params_json))]
    fn plan_detour(
        &self,
        py: Python<'_>,
        q0: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        tool_point_m: [f64; 3],
        obstacles: Obstacles<'_>,
        params_json: Option<&str>,
    ) -> PyResult<DetourRaw> {
        let (q0, goal) = (floats("q0_rad", q0)?, floats("goal_rad", goal)?);
        if let Some(i) = tool_point_m
            .iter()
            .position(|v| !v.is_finite() || v.abs() > 10.0)
        {
            return Err(invalid(format!(
                "invalid tool_point_m[{i}]: must be in [-10, 10] m"
            )));
        }
        let obstacles = obstacles.shapes()?;
        let params = self.params(params_json)?;
        let tool = ikinqp::nalgebra::Vector3::from(tool_point_m);
        with_corrector!(&self.inner, c => detour_raw(py, c, [&q0, &goal], tool, obstacles, params))
    }

    /// `ikq-corrector fk`'s document at q, as JSON.
    fn fk_json(&self, q: &Bound<'_, PyAny>) -> PyResult<String> {
        let q = floats("q_rad", q)?;
        with_corrector!(&self.inner, c => {
            Ok(fk_document(c, &finite_joints("q_rad", &q)?).to_string())
        })
    }

    /// The end-effector link's world pose at q: (position_m [3], rotation matrix, rows [3][3]);
    /// what `fk_json` says of it, without the rest of the document.
    fn eef_pose(&self, q: &Bound<'_, PyAny>) -> PyResult<([f64; 3], [[f64; 3]; 3])> {
        let q = floats("q_rad", q)?;
        with_corrector!(&self.inner, c => {
            let frames = ikinqp::kinematics::forward(c.model(), &finite_joints("q_rad", &q)?);
            let f = frames[c.model().eef_link()];
            let (t, r) = (f.translation.vector, f.rotation.to_rotation_matrix());
            let row = |i: usize| [r[(i, 0)], r[(i, 1)], r[(i, 2)]];
            Ok(([t.x, t.y, t.z], [row(0), row(1), row(2)]))
        })
    }

    /// The arm's controller as the corrector models it under these parameters
    /// (`ikinqp::qp::limits::controller_reach::ModelledController`).
    #[pyo3(signature = (params_json))]
    fn controller(&self, params_json: Option<&str>) -> PyResult<Controller> {
        let params = self.params(params_json)?;
        let model = ModelledController::of(&params).map_err(invalid)?;
        Ok(Controller {
            model,
            dof: self.inner.dof(),
        })
    }

    /// This robot's defaults with `overrides_json` (a JSON object) applied and validated, the
    /// one merge every request's parameters go through (`Params::with_overrides`), as JSON.
    fn resolved_json(&self, overrides_json: &str) -> PyResult<String> {
        let params = self.params(Some(overrides_json))?;
        serde_json::to_string(&params).map_err(|e| invalid(format!("invalid params: {e}")))
    }

    /// `ikq-corrector params`'s document (this robot's defaults and every range), as JSON.
    fn params_json(&self) -> String {
        with_corrector!(&self.inner, c => params_document(c).to_string())
    }
}

/// A world shape as an obstacle's JSON fields, a box with its `margin_m`.
fn shape_json(shape: &WorldShape) -> serde_json::Value {
    match shape {
        WorldShape::Box(b) => {
            let t = b.world_from_box.translation.vector;
            let q = b.world_from_box.rotation.quaternion();
            serde_json::json!({
                "id": b.id, "kind": "box", "center_m": [t.x, t.y, t.z],
                "half_extents_m": [b.half_extents_m.x, b.half_extents_m.y, b.half_extents_m.z],
                "quat_wxyz": [q.w, q.i, q.j, q.k], "margin_m": b.margin_m,
            })
        }
        WorldShape::Capsule { id, capsule, .. } => serde_json::json!({
            "id": id, "kind": "capsule",
            "a_m": [capsule.a.x, capsule.a.y, capsule.a.z],
            "b_m": [capsule.b.x, capsule.b.y, capsule.b.z],
            "radius_m": capsule.radius,
        }),
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Corrector>()?;
    m.add_class::<Scene>()?;
    m.add_class::<Controller>()?;
    m.add("MAX_OBSTACLES", ikinqp::scene::MAX_OBSTACLES)?;
    Ok(())
}
