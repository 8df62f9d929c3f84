//! Solving one step's QP.
//!
//! A dense objective (a task-space term) is first brought to the identity Hessian
//! ([`super::dense`]); what follows is then the same for both. The objective is diagonal, so under the box bounds alone the optimum is the unconstrained
//! optimum clamped to the box. When that point also satisfies every collision row it is the
//! optimum of the whole convex QP, and no solver runs. Otherwise the dual active-set solver
//! ([`super::active_set`]) solves it; where that can certify neither an optimum nor that there
//! is none, clarabel (the reference interior-point solver) does. Where there is none (certified,
//! or clarabel fails too), the bounded u nearest 0 is returned (u = 0, always feasible, unless
//! momentum puts it out of the controller's reach: then hardest braking). The certificate
//! saves the failsafe's steps, whose rows often cannot all hold, clarabel's slow way to the
//! same answer.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

use super::Problem;
use super::active_set::{Failure, solve_active_set};
use super::dense;
use crate::JointVector;

/// How far a solution may violate a row or bound and still count as feasible.
pub const FEASIBILITY_TOL: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The clamped unconstrained optimum satisfied every constraint.
    Clamped,
    /// Solved by the active-set solver.
    ActiveSet,
    /// Solved by clarabel (the active set could not certify an optimum).
    Clarabel,
    /// No solution (certified by the active set, or both solvers failed); holding (u = 0, or
    /// the hardest braking the controller allows).
    Hold,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution<const N: usize = 7> {
    pub u: JointVector<N>,
    pub method: Method,
}

/// Solve one step; `None` when the problem is not well formed (a NaN, an empty box, or a
/// dense Hessian that is not positive definite): the caller must not move on it. Nothing here
/// can panic on such input.
pub fn solve<const N: usize>(problem: &Problem<N>) -> Option<Solution<N>> {
    if !problem.is_well_formed() {
        return None;
    }
    if problem.objective.h_dense.is_none() {
        return Some(solve_well_formed(problem));
    }
    let t = dense::transform(problem)?;
    if !t.problem.is_well_formed() {
        return None;
    }
    let s = solve_well_formed(&t.problem);
    let u = match s.method {
        // holding is the box's point nearest 0 in u, not in v
        Method::Hold => problem.bounds.nearest_to_zero(),
        _ => t
            .u(&s.u)
            .zip_zip_map(&problem.bounds.lower, &problem.bounds.upper, |u, lo, hi| {
                u.clamp(lo, hi)
            }),
    };
    Some(Solution {
        u,
        method: s.method,
    })
}

fn solve_well_formed<const N: usize>(problem: &Problem<N>) -> Solution<N> {
    let o = &problem.objective;
    let free = -o.c.component_div(&o.h_diag);
    let clamped = free.zip_zip_map(&problem.bounds.lower, &problem.bounds.upper, |u, lo, hi| {
        u.clamp(lo, hi)
    });
    if problem.is_feasible(&clamped, FEASIBILITY_TOL) {
        return Solution {
            u: clamped,
            method: Method::Clamped,
        };
    }
    let hold = Solution {
        u: problem.bounds.nearest_to_zero(),
        method: Method::Hold,
    };
    match solve_active_set(problem) {
        Ok(u) => {
            return Solution {
                u,
                method: Method::ActiveSet,
            };
        }
        Err(Failure::Infeasible) => return hold,
        Err(Failure::Unsure) => {}
    }
    match solve_clarabel(problem) {
        Some(u) => Solution {
            u,
            method: Method::Clarabel,
        },
        None => hold,
    }
}

/// The reference solver: clarabel's interior point method on the whole problem.
pub fn solve_clarabel<const N: usize>(problem: &Problem<N>) -> Option<JointVector<N>> {
    let o = &problem.objective;
    // clarabel reads the upper triangle
    let h = o.hessian();
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..N {
        for i in 0..=j {
            if h[(i, j)] != 0.0 {
                pi.push(i);
                pj.push(j);
                pv.push(h[(i, j)]);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(N, N, pi, pj, pv);
    let m = problem.rows.len() + 2 * N;
    let (mut ri, mut ci, mut vals, mut b) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::with_capacity(m));
    for (r, row) in problem.rows.iter().enumerate() {
        for j in 0..N {
            if row.g[j] != 0.0 {
                ri.push(r);
                ci.push(j);
                vals.push(row.g[j]);
            }
        }
        b.push(row.h);
    }
    let base = problem.rows.len();
    for j in 0..N {
        ri.extend([base + j, base + N + j]);
        ci.extend([j, j]);
        vals.extend([1.0, -1.0]);
    }
    b.extend(problem.bounds.upper.iter());
    b.extend(problem.bounds.lower.iter().map(|v| -v));
    let a = CscMatrix::new_from_triplets(m, N, ri, ci, vals);
    // One thread: the machine's other core is the simulator's.
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .max_threads(1)
        .build()
        .ok()?;
    let cones = [NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&p, o.c.as_slice(), &a, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let u = JointVector::<N>::from_column_slice(&solver.solution.x);
    let u = u.zip_zip_map(&problem.bounds.lower, &problem.bounds.upper, |u, lo, hi| {
        u.clamp(lo, hi)
    });
    u.iter().all(|v| v.is_finite()).then_some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    const DOF: usize = 7;
    use crate::qp::{Bounds, Objective, Row};
    use approx::assert_relative_eq;
    use nalgebra::RowSVector;

    fn problem(rows: Vec<Row>) -> Problem {
        Problem {
            objective: Objective::diagonal(
                JointVector::from_element(2.0),
                JointVector::from_element(-2.0),
            ),
            bounds: Bounds {
                lower: JointVector::from_element(-0.5),
                upper: JointVector::from_element(0.8),
            },
            rows,
        }
    }

    #[test]
    fn unconstrained_optimum_is_clamped_without_the_solver() {
        let s = solve(&problem(vec![])).expect("well formed");
        assert_eq!(s.method, Method::Clamped);
        assert_relative_eq!(s.u, JointVector::from_element(0.8), epsilon = 1e-12);
    }

    #[test]
    fn an_active_row_is_solved_to_the_projection() {
        // minimise |u - 1|² subject to u_0 + u_1 <= 0.2 (and the box): u_0 = u_1 = 0.1
        let mut g = RowSVector::<f64, DOF>::zeros();
        g[0] = 1.0;
        g[1] = 1.0;
        let p = problem(vec![Row { g, h: 0.2 }]);
        let s = solve(&p).expect("well formed");
        assert_eq!(s.method, Method::ActiveSet);
        let reference = solve_clarabel(&p).expect("clarabel solves it");
        for u in [s.u, reference] {
            assert_relative_eq!(u[0], 0.1, epsilon = 1e-6);
            assert_relative_eq!(u[1], 0.1, epsilon = 1e-6);
            assert_relative_eq!(u[2], 0.8, epsilon = 1e-6);
        }
    }

    #[test]
    fn nan_or_an_empty_box_is_refused_not_clamped() {
        let mut p = problem(vec![]);
        p.objective.c[3] = f64::NAN;
        assert!(solve(&p).is_none());
        let mut p = problem(vec![]);
        p.bounds.lower[1] = 1.0;
        assert!(solve(&p).is_none());
    }
}
