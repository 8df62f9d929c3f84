//! A detour around what blocks the arm (issue 33): a joint-space path from q0 to a goal
//! configuration that keeps a clearance margin from the fixed world, the obstacles and the arm
//! itself, found by RRT-Connect (Kuffner and LaValle, 2000) and shortened by random shortcuts.
//!
//! The path is a *hint*, not a certificate: the loop executes it as ordinary proposals, and
//! every point the arm executes is still corrected and certified point by point (SAFE-1). So
//! the planner may check its edges by sampling: a configuration is valid when it is inside the
//! joint limits, its exact clearance from the world (table, mount, obstacles) is at least
//! `buffer_m + detour_clearance_m`, and from the arm itself at least `buffer_m` (an arm's own
//! links pass close by design: the Kinova's start keeps 2.3 cm); an edge is sampled at steps
//! short enough that, by the model's drift bound
//! ([`crate::kinematics::drift_bound_m_per_rad`]), no shape moves more than the clearance it
//! has to spare (never shorter than [`MIN_EDGE_STEP_RAD`]). An arm stuck in front of a block
//! starts closer than that: its first edges may keep only the clearance the start has, so long
//! as each ends where the full margin holds. Deterministic: the random numbers
//! come from a generator seeded by the request's numbers, so the same request gives the same
//! path (SAFE-5).

use crate::JointVector;
use crate::correct::Corrector;
use crate::error::{Error, Result};
use crate::geometry::WorldShape;
use crate::params::Params;

/// The shortest step an edge check takes (rad, largest joint): where the clearance to spare is
/// small the drift bound would ask for tiny steps.
pub const MIN_EDGE_STEP_RAD: f64 = 0.02;
/// How far one RRT extension goes (rad, largest joint).
pub const EXTEND_STEP_RAD: f64 = 0.3;
/// Shortcut attempts on a found path.
pub const SHORTCUTS: usize = 200;
/// How far from q0 an unlimited joint is sampled (rad): half a turn either way.
pub const UNLIMITED_SPAN_RAD: f64 = std::f64::consts::PI;
/// A goal inside the margin is moved: up to this many samples around it, ...
pub const GOAL_SAMPLES: usize = 300;
/// ... each joint within this of it (rad; the spread grows from a tenth of it), ...
pub const GOAL_SPREAD_RAD: f64 = 1.5;
/// ... the tool point pulled back to where the goal has it by damped least squares ...
pub const GOAL_IK_ITERATIONS: usize = 12;
/// ... to within this (m); the nearest of the first `GOAL_CANDIDATES` found is the goal.
pub const GOAL_TOLERANCE_M: f64 = 0.005;
pub const GOAL_CANDIDATES: usize = 6;
/// What a goal keeps beyond the buffer from the world (m); the way there keeps
/// `detour_clearance_m` wherever it is not near the start or the goal.
pub const GOAL_MARGIN_M: f64 = 0.005;

/// A detour request: from the measured `q0` to `goal`, against the fixed environment plus
/// `obstacles` (a moving one by its enclosure over the first control step under its
/// assumption, [`crate::motion::step_enclosures`]; later steps are the corrections'). A goal
/// inside the margin is moved to a configuration near it that keeps `tool_point_m` (a point
/// fixed to the end effector, in its frame: the tip of a held peg; the link's origin by
/// default) where the goal has it.
#[derive(Debug, Clone)]
pub struct DetourRequest<const N: usize = 7> {
    pub q0: JointVector<N>,
    pub goal: JointVector<N>,
    pub tool_point_m: nalgebra::Vector3<f64>,
    pub obstacles: std::sync::Arc<[WorldShape]>,
    pub params: Params,
}

/// A found detour: the configurations to pass through, q0 first and the goal last (the goal
/// asked for, or where it was moved to keep the margin), each with its exact clearance; and
/// the work it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Detour<const N: usize = 7> {
    pub waypoints: Vec<JointVector<N>>,
    /// How far the goal was moved (rad, largest joint): 0 when it kept the margin.
    pub goal_moved_rad: f64,
    pub clearances_m: Vec<f64>,
    /// RRT iterations used (each one extension and one connection attempt).
    pub iterations: u32,
    /// Exact clearance queries made.
    pub checks: u32,
}

/// Why no detour came back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoDetour {
    /// The start does not keep the planner's clearance (it plans only from a valid start).
    StartInvalid,
    /// The goal does not keep it, nor any configuration sampled around it with the end
    /// effector within `GOAL_TOLERANCE_M`.
    GoalInvalid,
    /// No path within `detour_max_iterations`.
    NotFound,
}

impl NoDetour {
    pub fn name(self) -> &'static str {
        match self {
            Self::StartInvalid => "start_invalid",
            Self::GoalInvalid => "goal_invalid",
            Self::NotFound => "not_found",
        }
    }
}

/// SplitMix64 (Steele, Lea and Flood 2014): small, fast and seedable, enough for sampling.
struct Rng(u64);

impl Rng {
    fn seeded<const N: usize>(a: &JointVector<N>, b: &JointVector<N>) -> Self {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        for v in a.iter().chain(b.iter()) {
            s = (s ^ v.to_bits())
                .rotate_left(23)
                .wrapping_mul(0xBF58_476D_1CE4_E5B9);
        }
        Self(s)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}

/// One tree of RRT-Connect: configurations and each one's parent (the root's is itself).
struct Tree<const N: usize> {
    nodes: Vec<JointVector<N>>,
    parent: Vec<usize>,
}

impl<const N: usize> Tree<N> {
    fn rooted(q: JointVector<N>) -> Self {
        Self {
            nodes: vec![q],
            parent: vec![0],
        }
    }

    fn nearest(&self, q: &JointVector<N>) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = (n - q).norm_squared();
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    fn add(&mut self, q: JointVector<N>, parent: usize) -> usize {
        self.nodes.push(q);
        self.parent.push(parent);
        self.nodes.len() - 1
    }

    /// The configurations from node `i` back to the root.
    fn to_root(&self, mut i: usize) -> Vec<JointVector<N>> {
        let mut out = vec![self.nodes[i]];
        while self.parent[i] != i {
            i = self.parent[i];
            out.push(self.nodes[i]);
        }
        out
    }
}

/// What an extension reached.
enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

/// The planner's view of one request: validity and edge checks, counted.
struct Space<'a, const N: usize> {
    corrector: &'a Corrector<N>,
    obstacles: &'a [WorldShape],
    /// What the world must keep (buffer + detour clearance) and the arm itself (buffer).
    required_m: f64,
    self_required_m: f64,
    /// The start and the goal, which may lie inside the margin by up to `root_slack_m`.
    roots: [JointVector<N>; 2],
    root_slack_m: f64,
    influence_m: f64,
    lower: JointVector<N>,
    upper: JointVector<N>,
    drift_max_m_per_rad: f64,
    checks: u32,
}

impl<const N: usize> Space<'_, N> {
    /// The exact clearance at q to spare (the least of the world's beyond `required_m` and the
    /// arm's own beyond `self_required_m`: valid where it is ≥ 0), and the exact clearance; None
    /// outside the sampling box (the joint limits).
    fn spare(&mut self, q: &JointVector<N>) -> Option<(f64, f64)> {
        if (0..N).any(|i| q[i] < self.lower[i] || q[i] > self.upper[i]) {
            return None;
        }
        self.checks += 1;
        let here = self
            .corrector
            .clearance(q, self.obstacles, self.influence_m);
        let mut spare = here.min_distance_m - self.self_required_m;
        for pair in &here.close {
            if pair.link2.is_none() {
                spare = spare.min(pair.proximity.distance_m - self.required_m);
            }
        }
        Some((spare, here.min_distance_m))
    }

    /// A goal need keep only `GOAL_MARGIN_M` beyond the buffer from the world (the tool at a
    /// target beside a block). From the arm itself it is relaxed by as much, which leaves it
    /// only out of contact (≥ 0 m; the arm's own links are held to the buffer by each correction
    /// on the way, so a goal closer than that is approached, not reached).
    fn valid_goal_at(&mut self, q: &JointVector<N>) -> bool {
        let relaxed = self.required_m - self.self_required_m - GOAL_MARGIN_M;
        self.spare(q)
            .is_some_and(|(spare, _)| spare >= -relaxed.max(0.0))
    }

    /// Whether the straight joint-space segment a–b keeps the clearance; `b_is_new`: b is a
    /// configuration to add (it must keep the full margin), else a node already checked.
    /// Along an edge that touches a root (the start or the goal), which may lie inside the
    /// margin, the samples keep what the roots keep (`root_slack_m`), at `MIN_EDGE_STEP_RAD`;
    /// elsewhere they keep the full margin, at steps no shape can cross the clearance to spare
    /// in (by the drift bound), at least `MIN_EDGE_STEP_RAD` long.
    fn edge(&mut self, a: &JointVector<N>, b: &JointVector<N>, b_is_new: bool) -> bool {
        let d = b - a;
        let length = d.amax();
        if length == 0.0 {
            return true;
        }
        let at_root = self.roots.iter().any(|r| r == a || r == b);
        let slack = if at_root { self.root_slack_m } else { 0.0 };
        let mut s = 0.0;
        let mut spare = 0.0;
        loop {
            let step = if at_root {
                MIN_EDGE_STEP_RAD
            } else {
                (spare / (self.drift_max_m_per_rad * N as f64)).max(MIN_EDGE_STEP_RAD)
            };
            s = (s + step / length).min(1.0);
            let end = s >= 1.0;
            if end && !b_is_new {
                return true;
            }
            let need = if end { 0.0 } else { -slack };
            match self.spare(&(a + d * s)) {
                Some((left, _)) if left >= need => spare = left,
                _ => return false,
            }
            if end {
                return true;
            }
        }
    }

    fn sample(&self, rng: &mut Rng) -> JointVector<N> {
        JointVector::<N>::from_fn(|i, _| {
            self.lower[i] + rng.unit() * (self.upper[i] - self.lower[i])
        })
    }

    /// One step of `tree` from its node nearest `q` towards `q` (a sample, or a node of the
    /// other tree: `q_is_node`), at most `EXTEND_STEP_RAD`.
    fn extend(&mut self, tree: &mut Tree<N>, q: &JointVector<N>, q_is_node: bool) -> Extend {
        let near = tree.nearest(q);
        let from = tree.nodes[near];
        let d = q - from;
        let length = d.amax();
        let (to, reached) = if length <= EXTEND_STEP_RAD {
            (*q, true)
        } else {
            (from + d * (EXTEND_STEP_RAD / length), false)
        };
        if !self.edge(&from, &to, !(reached && q_is_node)) {
            return Extend::Trapped;
        }
        let i = tree.add(to, near);
        if reached {
            Extend::Reached(i)
        } else {
            Extend::Advanced(i)
        }
    }

    /// Extend `tree` towards `q` until it reaches it or is trapped.
    fn connect(&mut self, tree: &mut Tree<N>, q: &JointVector<N>) -> Extend {
        loop {
            match self.extend(tree, q, true) {
                Extend::Advanced(_) => continue,
                other => return other,
            }
        }
    }
}

impl<const N: usize> Space<'_, N> {
    /// RRT-Connect from `from` to `to`: the direct edge if it is clear, else two trees, one
    /// grown towards a sample and the other connected to what it added, swapping each time,
    /// for at most `max_iterations`. The path (from → to) if found, and the iterations spent.
    fn search(
        &mut self,
        from: JointVector<N>,
        to: JointVector<N>,
        rng: &mut Rng,
        max_iterations: u32,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<(Option<Vec<JointVector<N>>>, u32)> {
        if self.edge(&from, &to, false) {
            return Ok((Some(vec![from, to]), 0));
        }
        let mut start = Tree::rooted(from);
        let mut goal = Tree::rooted(to);
        let mut a_is_start = true;
        let mut iterations = 0;
        while iterations < max_iterations {
            if !keep_going() {
                return Err(Error::Deadline {
                    steps_done: iterations as usize,
                    steps: max_iterations as usize,
                });
            }
            iterations += 1;
            let sample = self.sample(rng);
            let (a, b) = if a_is_start {
                (&mut start, &mut goal)
            } else {
                (&mut goal, &mut start)
            };
            let added = match self.extend(a, &sample, false) {
                Extend::Trapped => None,
                Extend::Reached(i) | Extend::Advanced(i) => Some(i),
            };
            if let Some(i) = added {
                let target = a.nodes[i];
                if let Extend::Reached(j) = self.connect(b, &target) {
                    let (si, gi) = if a_is_start { (i, j) } else { (j, i) };
                    let mut path = start.to_root(si);
                    path.reverse();
                    path.extend(goal.to_root(gi).into_iter().skip(1));
                    return Ok((Some(path), iterations));
                }
            }
            a_is_start = !a_is_start;
        }
        Ok((None, iterations))
    }

    /// Up to [`SHORTCUTS`] random shortcuts of `path`, each kept where its edge is clear. A
    /// pair that failed stays failed until the path changes: it is drawn but not checked again
    /// (the same path as checking it, at a fraction of the work), and once every pair has
    /// failed the path is as short as shortcuts make it.
    fn shortcut(&mut self, mut path: Vec<JointVector<N>>, rng: &mut Rng) -> Vec<JointVector<N>> {
        let mut failed = std::collections::HashSet::new();
        for _ in 0..SHORTCUTS {
            let k = path.len();
            if k < 3 || failed.len() == (k - 1) * (k - 2) / 2 {
                break;
            }
            let i = rng.below(k - 2);
            let j = i + 2 + rng.below(k - i - 2);
            if failed.contains(&(i, j)) {
                continue;
            }
            if self.edge(&path[i], &path[j], false) {
                path.drain(i + 1..j);
                failed.clear();
            } else {
                failed.insert((i, j));
            }
        }
        path
    }
}

impl<const N: usize> Corrector<N> {
    /// `goal` if it keeps the planner's margin, else the valid configuration nearest it among
    /// the first `GOAL_CANDIDATES` found: samples around it (the spread growing to
    /// `GOAL_SPREAD_RAD`), each with the tool point pulled back to where the goal has it
    /// (damped least squares on its position, the orientation free). Where the policy wants the
    /// tool, with the arm turned so that nothing is in the way there (a gripper beside a block).
    fn valid_goal(
        &self,
        space: &mut Space<'_, N>,
        goal: &JointVector<N>,
        tool: &nalgebra::Vector3<f64>,
        rng: &mut Rng,
    ) -> Option<JointVector<N>> {
        if space.valid_goal_at(goal) {
            return Some(*goal);
        }
        let eef = self.model.eef_link();
        let tool_at =
            |frames: &[nalgebra::Isometry3<f64>]| frames[eef] * nalgebra::Point3::from(*tool);
        let target = tool_at(&crate::kinematics::forward(&self.model, goal));
        let mut found: Vec<JointVector<N>> = Vec::new();
        for k in 0..GOAL_SAMPLES {
            let spread = GOAL_SPREAD_RAD * (0.1 + 0.9 * k as f64 / GOAL_SAMPLES as f64);
            let mut q = goal + JointVector::<N>::from_fn(|_, _| spread * (2.0 * rng.unit() - 1.0));
            let mut error = f64::INFINITY;
            for _ in 0..GOAL_IK_ITERATIONS {
                let frames = crate::kinematics::forward(&self.model, &q);
                let at = tool_at(&frames);
                let e = target - at;
                error = e.norm();
                if error <= 1e-4 {
                    break;
                }
                let j = crate::kinematics::point_jacobian(&self.model, &frames, eef, &at);
                let jjt = j * j.transpose() + nalgebra::Matrix3::identity() * 1e-4;
                let Some(inv) = jjt.try_inverse() else { break };
                q += j.transpose() * (inv * e);
            }
            if error <= GOAL_TOLERANCE_M && space.valid_goal_at(&q) {
                found.push(q);
                if found.len() == GOAL_CANDIDATES {
                    break;
                }
            }
        }
        found
            .into_iter()
            .min_by(|a, b| (a - goal).norm().total_cmp(&(b - goal).norm()))
    }

    /// A detour from `req.q0` to `req.goal` (module docs), or why there is none. `keep_going`
    /// is asked every iteration, as a correction's is.
    pub fn plan_detour(
        &self,
        req: &DetourRequest<N>,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<std::result::Result<Detour<N>, NoDetour>> {
        let p = &req.params;
        p.validate()?;
        crate::motion::check_measured_speeds(&req.obstacles, p)?;
        self.validate_state(
            &req.q0,
            &JointVector::<N>::zeros(),
            &[("goal_rad", Some(&req.goal))],
        )?;
        // A moving obstacle counts where it can be during the first control step, as the
        // correction plans that step: the path is a hint, and where the obstacle goes later
        // each correction along it plans for (a box at rest grown by all its speed bound
        // allows over the horizon would swallow the arm stopped at its buffer).
        let obstacles = crate::motion::step_enclosures(&req.obstacles, p, 0);
        let margin = p.joint_limit_margin_rad;
        let (lo, hi) = (self.model.lower_rad(), self.model.upper_rad());
        let lower = JointVector::<N>::from_fn(|i, _| {
            (lo[i] + margin).max(req.q0[i].min(req.goal[i]) - UNLIMITED_SPAN_RAD)
        });
        let upper = JointVector::<N>::from_fn(|i, _| {
            (hi[i] - margin).min(req.q0[i].max(req.goal[i]) + UNLIMITED_SPAN_RAD)
        });
        let mut space = Space {
            corrector: self,
            obstacles: &obstacles,
            required_m: p.buffer_m + p.detour_clearance_m,
            self_required_m: p.buffer_m,
            influence_m: p.influence_m.max(p.buffer_m + p.detour_clearance_m),
            lower,
            upper,
            drift_max_m_per_rad: self.drift_m_per_rad().iter().copied().fold(0.0, f64::max),
            roots: [req.q0, req.goal],
            root_slack_m: 0.0,
            checks: 0,
        };
        // A start inside the margin (an arm stuck at the buffer of what blocks it) may leave
        // through clearance no lower than its own, and the goal (the tool beside the block) be
        // reached through the goal's; a start inside the buffer is the failsafe's.
        let start_slack = match space.spare(&req.q0) {
            Some((spare, clear)) if clear >= p.buffer_m => (-spare).max(0.0),
            _ => return Ok(Err(NoDetour::StartInvalid)),
        };
        let mut rng = Rng::seeded(&req.q0, &req.goal);
        let Some(goal_q) = self.valid_goal(&mut space, &req.goal, &req.tool_point_m, &mut rng)
        else {
            return Ok(Err(NoDetour::GoalInvalid));
        };
        let goal_slack = space
            .spare(&goal_q)
            .map_or(0.0, |(spare, _)| (-spare).max(0.0));
        space.roots = [req.q0, goal_q];
        space.root_slack_m = start_slack.max(goal_slack);
        let (path, iterations) = match space.search(
            req.q0,
            goal_q,
            &mut rng,
            p.detour_max_iterations,
            keep_going,
        )? {
            (Some(path), iterations) => (path, iterations),
            (None, _) => return Ok(Err(NoDetour::NotFound)),
        };
        let path = space.shortcut(path, &mut rng);
        let clearances_m = path
            .iter()
            .map(|q| space.spare(q).map_or(f64::NEG_INFINITY, |(_, c)| c))
            .collect();
        Ok(Ok(Detour {
            waypoints: path,
            goal_moved_rad: (goal_q - req.goal).amax(),
            clearances_m,
            iterations,
            checks: space.checks,
        }))
    }
}
