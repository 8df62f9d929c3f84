//! A dual active-set solver (Goldfarb and Idnani, 1983) for the shape of this QP: diagonal H,
//! a box and a few rows, one variable per joint (N).
//!
//! With s = √h and v = s ∘ u the objective is ½|v − v₀|² (v₀ = −c / s), so a step's QP is the
//! projection of v₀ onto a polyhedron. The method starts at v₀ (the unconstrained optimum, dual
//! feasible), adds the most violated constraint, moves along its normal projected onto the
//! null space of the active normals, and drops an active constraint whose multiplier would turn
//! negative. Every iterate stays dual feasible, so the first primal-feasible one is the optimum.
//! At most N constraints are active; their span is recomputed each iteration (Gram–Schmidt on
//! at most N × N), which is cheaper here than updating factors. No allocation.
//!
//! Where no step can reduce a violated constraint's violation, the constraint's normal is a
//! combination of the active normals with signs that prove the problem infeasible (Farkas):
//! that certificate is checked on its own numbers, with a margin for rounding and for the
//! tolerance any solver's answer is accepted at, and then answered [`Failure::Infeasible`], so
//! nobody need try again. Anything else it cannot certify (an infeasibility without a margin,
//! degeneracy beyond its tolerances, the iteration cap) is [`Failure::Unsure`]: the caller then
//! asks clarabel, the reference solver.

use super::{Problem, Row};
use crate::JointVector;

/// Largest violation (in the row's own units) an answer may keep.
const VIOLATION_TOL: f64 = 1e-11;
/// A constraint whose normal keeps less than this share of its length outside the active span
/// counts as linearly dependent on the active set.
const DEPENDENCE_TOL: f64 = 1e-9;
/// Iterations before giving up (each adds or drops one constraint).
const MAX_ITERATIONS: usize = 200;
/// An infeasibility counts as certified only if no point violates every constraint by less
/// than this (in the rows' own units): far above rounding and above the tolerance clarabel's
/// answers are accepted at, so clarabel could not have found one either.
pub const INFEASIBLE_MARGIN: f64 = 1e-6;

/// Why there is no answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// No point violates the constraints by less than [`INFEASIBLE_MARGIN`] (a checked Farkas
    /// certificate): no solver can do better.
    Infeasible,
    /// Not certified either way: ask the reference solver.
    Unsure,
}

/// Constraint `index` of the problem, scaled into v-space: rows first, then the upper bounds,
/// then the lower bounds.
fn constraint<const N: usize>(
    problem: &Problem<N>,
    inv_s: &JointVector<N>,
    index: usize,
) -> (JointVector<N>, f64) {
    let rows = problem.rows.len();
    if index < rows {
        let Row { g, h } = &problem.rows[index];
        (g.transpose().component_mul(inv_s), *h)
    } else {
        let j = (index - rows) % N;
        let mut a = JointVector::<N>::zeros();
        if index - rows < N {
            a[j] = inv_s[j];
            (a, problem.bounds.upper[j])
        } else {
            a[j] = -inv_s[j];
            (a, -problem.bounds.lower[j])
        }
    }
}

/// The active set: constraint indices, their normals and multipliers.
struct Active<const N: usize> {
    len: usize,
    index: [usize; N],
    normal: [JointVector<N>; N],
    lambda: [f64; N],
}

impl<const N: usize> Active<N> {
    fn remove(&mut self, k: usize) {
        for i in k..self.len - 1 {
            self.index[i] = self.index[i + 1];
            self.normal[i] = self.normal[i + 1];
            self.lambda[i] = self.lambda[i + 1];
        }
        self.len -= 1;
    }

    /// For a normal a: z, its part outside the span of the active normals, and r, the
    /// coefficients of its part inside (a = z + Σ rᵢ nᵢ). Modified Gram–Schmidt: Q R = N.
    fn split(&self, a: &JointVector<N>) -> (JointVector<N>, [f64; N]) {
        let mut q = [JointVector::<N>::zeros(); N];
        let mut r = [[0.0; N]; N];
        for i in 0..self.len {
            let mut w = self.normal[i];
            for (k, qk) in q.iter().enumerate().take(i) {
                r[k][i] = qk.dot(&w);
                w -= qk * r[k][i];
            }
            r[i][i] = w.norm();
            q[i] = w / r[i][i];
        }
        let mut z = *a;
        let mut y = [0.0; N];
        for i in 0..self.len {
            y[i] = q[i].dot(&z);
            z -= q[i] * y[i];
        }
        // back substitution R x = y
        let mut x = [0.0; N];
        for i in (0..self.len).rev() {
            let tail: f64 = (i + 1..self.len).map(|k| r[i][k] * x[k]).sum();
            x[i] = (y[i] - tail) / r[i][i];
        }
        (z, x)
    }
}

/// The optimum of a well-formed problem, or why there is none (see the module docs).
pub fn solve_active_set<const N: usize>(problem: &Problem<N>) -> Result<JointVector<N>, Failure> {
    solve_with_multipliers(problem).map(|(u, _)| u)
}

/// Whether constraint `p` (normal `a`, bound `b`), dependent on the active set with
/// coefficients `r` (all ≤ 0: a = Σ rᵢ nᵢ + residual), proves the problem infeasible: adding
/// `p` to the active constraints weighted by −rᵢ ≥ 0 gives residual · v ≤ b − Σ rᵢ bᵢ, and
/// no v in the box (|v| ≤ `v_max`) satisfies that even with every constraint relaxed by
/// [`INFEASIBLE_MARGIN`].
fn certifies_infeasible<const N: usize>(
    problem: &Problem<N>,
    inv_s: &JointVector<N>,
    active: &Active<N>,
    (a, b): (&JointVector<N>, f64),
    r: &[f64; N],
    v_max: f64,
) -> bool {
    let mut residual = *a;
    let mut rhs = b;
    let mut weight = 1.0;
    for (&ri, &index) in r.iter().zip(&active.index).take(active.len) {
        if ri > 0.0 {
            return false;
        }
        let (n, bi) = constraint(problem, inv_s, index);
        residual -= n * ri;
        rhs -= ri * bi;
        weight -= ri;
    }
    rhs + INFEASIBLE_MARGIN * weight + residual.norm() * v_max < 0.0
}

/// The optimum and the active set that certifies it: at the optimum each active constraint's
/// multiplier is its Lagrange multiplier (the same in v- and u-space, since a·v = g·u).
/// The largest |v| in the box (v = s ∘ u).
fn box_radius<const N: usize>(problem: &Problem<N>, s: &JointVector<N>) -> f64 {
    (0..N)
        .map(|j| {
            (s[j]
                * problem.bounds.lower[j]
                    .abs()
                    .max(problem.bounds.upper[j].abs()))
            .powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// Of the `total` constraints not active, the most violated at `v`, relative to its normal's
/// length (the first of equals); None when every one holds within [`VIOLATION_TOL`].
fn most_violated<const N: usize>(
    problem: &Problem<N>,
    inv_s: &JointVector<N>,
    active: &Active<N>,
    v: &JointVector<N>,
    total: usize,
) -> Option<usize> {
    let mut worst: Option<(usize, f64)> = None;
    for i in (0..total).filter(|i| !active.index[..active.len].contains(i)) {
        let (a, b) = constraint(problem, inv_s, i);
        let violation = a.dot(v) - b;
        if violation > VIOLATION_TOL {
            let scaled = violation / a.norm();
            if worst.is_none_or(|(_, w)| scaled > w) {
                worst = Some((i, scaled));
            }
        }
    }
    worst.map(|(i, _)| i)
}

fn solve_with_multipliers<const N: usize>(
    problem: &Problem<N>,
) -> Result<(JointVector<N>, Active<N>), Failure> {
    let o = &problem.objective;
    if o.h_diag.iter().any(|&h| h <= 0.0) {
        return Err(Failure::Unsure);
    }
    let s = o.h_diag.map(f64::sqrt);
    let inv_s = s.map(|v| 1.0 / v);
    let v_max = box_radius(problem, &s);
    let mut v = -o.c.component_mul(&inv_s);
    let total = problem.rows.len() + 2 * N;
    let mut active = Active {
        len: 0,
        index: [0; N],
        normal: [JointVector::<N>::zeros(); N],
        lambda: [0.0; N],
    };
    let mut iterations = 0;
    loop {
        let Some(p) = most_violated(problem, &inv_s, &active, &v, total) else {
            let u = v.component_mul(&inv_s);
            return if u.iter().all(|x| x.is_finite()) {
                Ok((u, active))
            } else {
                Err(Failure::Unsure)
            };
        };
        let (a, b) = constraint(problem, &inv_s, p);
        let mut lambda_p = 0.0;
        // add p, dropping active constraints as their multipliers reach zero
        loop {
            iterations += 1;
            if iterations > MAX_ITERATIONS {
                return Err(Failure::Unsure);
            }
            let (z, r) = active.split(&a);
            let independent = z.norm() > DEPENDENCE_TOL * a.norm();
            let violation = a.dot(&v) - b;
            let full = if independent {
                violation / z.norm_squared()
            } else {
                f64::INFINITY
            };
            let (partial, drop) = (0..active.len)
                .filter(|&i| r[i] > 0.0)
                .map(|i| (active.lambda[i] / r[i], i))
                .fold((f64::INFINITY, None), |best, (t, i)| {
                    if t < best.0 { (t, Some(i)) } else { best }
                });
            let t = full.min(partial);
            if !t.is_finite() {
                // No step reduces the violation: infeasible, if the numbers prove it.
                let proof = certifies_infeasible(problem, &inv_s, &active, (&a, b), &r, v_max);
                return Err(if proof {
                    Failure::Infeasible
                } else {
                    Failure::Unsure
                });
            }
            if independent {
                v -= z * t;
            }
            for (lambda, ri) in active.lambda[..active.len].iter_mut().zip(r) {
                *lambda -= t * ri;
            }
            lambda_p += t;
            if full <= partial {
                let k = active.len;
                if k == N {
                    return Err(Failure::Unsure);
                }
                active.index[k] = p;
                active.normal[k] = a;
                active.lambda[k] = lambda_p;
                active.len += 1;
                break;
            }
            active.remove(drop.ok_or(Failure::Unsure)?);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    const DOF: usize = 7;
    use crate::qp::solve::solve_clarabel;
    use crate::qp::{Bounds, Objective};
    use nalgebra::RowSVector;
    use proptest::prelude::*;

    fn objective_value(p: &Problem, u: &JointVector) -> f64 {
        0.5 * u.dot(&p.objective.h_diag.component_mul(u)) + p.objective.c.dot(u)
    }

    fn vector() -> impl Strategy<Value = [f64; DOF]> {
        prop::array::uniform7(-1.0..1.0f64)
    }

    /// Problems of this QP's shape: positive diagonal, a box around a random point, rows
    /// through random normals that may or may not cut the unconstrained optimum away.
    fn problems() -> impl Strategy<Value = Problem> {
        (
            prop::array::uniform7(0.01..10.0f64),
            vector(),
            vector(),
            prop::array::uniform7(0.05..2.0f64),
            prop::collection::vec((vector(), -0.5..0.5f64), 0..12),
        )
            .prop_map(|(h, c, mid, half, rows)| Problem {
                objective: Objective::diagonal(JointVector::from(h), JointVector::from(c) * 3.0),
                bounds: Bounds {
                    lower: JointVector::from(mid) - JointVector::from(half),
                    upper: JointVector::from(mid) + JointVector::from(half),
                },
                rows: rows
                    .into_iter()
                    .map(|(g, h)| Row {
                        g: RowSVector::from(g),
                        h,
                    })
                    .collect(),
            })
    }

    /// The Lagrange dual function at multipliers λ ≥ 0 of the active constraints: a lower bound
    /// on every feasible point's objective (weak duality), whatever solver produced λ.
    fn dual_value(p: &Problem, active: &Active<7>) -> f64 {
        let ones = JointVector::from_element(1.0);
        let mut pull = p.objective.c;
        let mut offset = 0.0;
        for (&index, &lambda) in active.index.iter().zip(&active.lambda).take(active.len) {
            let (a, b) = constraint(p, &ones, index);
            pull += a * lambda;
            offset += lambda * b;
        }
        let x = -pull.component_div(&p.objective.h_diag);
        objective_value(p, &x)
            + active.index[..active.len]
                .iter()
                .zip(&active.lambda)
                .map(|(&index, &lambda)| lambda * constraint(p, &ones, index).0.dot(&x))
                .sum::<f64>()
            - offset
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Every answer is feasible and certified optimal by its own multipliers (λ ≥ 0 and a
        /// duality gap at rounding level: no feasible point does better, independently of how
        /// they were found), and where clarabel solves the problem, both reach the same objective
        /// within clarabel's tolerances: its answer may leave rows violated by ~1e-9, which at
        /// multipliers in the thousands (nearly dependent active rows) is worth ~1e-6 of
        /// objective, so that comparison is relative to the multipliers' size.
        #[test]
        fn agrees_with_clarabel(p in problems()) {
            let reference = solve_clarabel(&p);
            let ours = solve_with_multipliers(&p);
            if let Ok((u, active)) = &ours {
                prop_assert!(p.is_feasible(u, 1e-9), "infeasible answer {u}");
                let lambdas = &active.lambda[..active.len];
                prop_assert!(lambdas.iter().all(|&l| l >= -1e-9), "negative multiplier {lambdas:?}");
                let scale = 1.0 + objective_value(&p, u).abs() + lambdas.iter().sum::<f64>();
                let gap = objective_value(&p, u) - dual_value(&p, active);
                prop_assert!(gap.abs() <= 1e-9 * scale, "duality gap {gap:e} at scale {scale}");
                if let Some(r) = reference {
                    let difference = objective_value(&p, u) - objective_value(&p, &r);
                    prop_assert!(difference.abs() <= 1e-6 * scale, "objectives differ by {difference:e}");
                }
            }
            if reference.is_some_and(|r| p.is_feasible(&r, 1e-9)) {
                prop_assert!(ours.is_ok(), "clarabel found a feasible optimum, we did not");
            }
            // A certified infeasibility: clarabel finds no point either, not even one within
            // the margin.
            if matches!(ours, Err(Failure::Infeasible)) {
                prop_assert!(
                    reference.is_none_or(|r| !p.is_feasible(&r, INFEASIBLE_MARGIN)),
                    "certified infeasible, but clarabel found {reference:?}"
                );
            }
        }

        /// Infeasible problems of the failsafe's shape (the box cannot reach what a row asks):
        /// most are certified, and never one that clarabel can solve.
        #[test]
        fn certified_infeasibility_is_never_wrong(p in problems(), row in vector(), gap in 0.0..0.5f64) {
            let mut p = p;
            let g = RowSVector::from(row);
            // Within the box g·u ≥ min over the box; ask for less than that minus the gap.
            let least: f64 = (0..DOF)
                .map(|j| (g[j] * p.bounds.lower[j]).min(g[j] * p.bounds.upper[j]))
                .sum();
            p.rows.push(Row { g, h: least - gap });
            let ours = solve_with_multipliers(&p);
            if matches!(ours, Err(Failure::Infeasible)) {
                let reference = solve_clarabel(&p);
                prop_assert!(
                    reference.is_none_or(|r| !p.is_feasible(&r, INFEASIBLE_MARGIN)),
                    "certified infeasible, but clarabel found {reference:?}"
                );
            }
            prop_assert!(ours.is_err() || gap < 1e-9, "an infeasible problem answered");
        }
    }

    #[test]
    fn infeasible_rows_get_no_answer() {
        let mut g = RowSVector::<f64, DOF>::zeros();
        g[0] = 1.0;
        let p = Problem {
            objective: Objective::diagonal(JointVector::from_element(1.0), JointVector::zeros()),
            bounds: Bounds {
                lower: JointVector::from_element(-1.0),
                upper: JointVector::from_element(1.0),
            },
            // u_0 <= -0.5 and -u_0 <= -0.5 cannot both hold
            rows: vec![Row { g, h: -0.5 }, Row { g: -g, h: -0.5 }],
        };
        assert_eq!(solve_active_set(&p), Err(Failure::Infeasible));
        // Only just infeasible (by less than the margin): not certified, clarabel decides.
        let q = Problem {
            rows: vec![Row { g, h: 0.0 }, Row { g: -g, h: -1e-8 }],
            ..p
        };
        assert_eq!(solve_active_set(&q), Err(Failure::Unsure));
    }
}
