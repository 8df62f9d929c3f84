//! A step whose cost couples the joints (a task-space term, H dense), brought to the shape the
//! solvers take.
//!
//! With H = L Lᵀ (Cholesky) and v = Lᵀ u, ½ uᵀHu + cᵀu = ½ |v − v₀|² + const (v₀ = −L⁻¹c):
//! the identity Hessian. A row g·u ≤ h becomes (L⁻¹gᵀ)·v ≤ h, and each side of the box on u
//! becomes such a row. The box on v is the box on u's image under Lᵀ (interval arithmetic), so
//! it holds wherever the rows do and removes no point. The same problem, so the same optimum
//! and the same infeasibility: the active set's Farkas certificate carries over unchanged.

use nalgebra::{Cholesky, RowSVector, SMatrix};

use super::{Bounds, Objective, Problem, Row};
use crate::JointVector;

/// A dense problem in v = Lᵀu, and the way back to u.
pub struct Transformed<const N: usize> {
    pub problem: Problem<N>,
    /// L⁻ᵀ: u = back · v.
    back: SMatrix<f64, N, N>,
}

impl<const N: usize> Transformed<N> {
    /// u of a v.
    pub fn u(&self, v: &JointVector<N>) -> JointVector<N> {
        self.back * v
    }
}

/// The problem in v; None where H is not positive definite (the caller must not move on it).
pub fn transform<const N: usize>(problem: &Problem<N>) -> Option<Transformed<N>> {
    let o = &problem.objective;
    let chol = Cholesky::new(o.hessian())?;
    let l = chol.l();
    let back = l.transpose().try_inverse()?;
    // g·u = g·(back v) = (g back)·v
    let row = |g: &RowSVector<f64, N>, h: f64| Row { g: g * back, h };
    let mut rows: Vec<Row<N>> = problem.rows.iter().map(|r| row(&r.g, r.h)).collect();
    let b = &problem.bounds;
    for j in 0..N {
        let mut e = RowSVector::<f64, N>::zeros();
        e[j] = 1.0;
        rows.push(row(&e, b.upper[j]));
        rows.push(row(&-e, -b.lower[j]));
    }
    let lt = l.transpose();
    let (mut lower, mut upper) = (JointVector::<N>::zeros(), JointVector::<N>::zeros());
    for i in 0..N {
        for j in 0..N {
            let (a, z) = (lt[(i, j)] * b.lower[j], lt[(i, j)] * b.upper[j]);
            lower[i] += a.min(z);
            upper[i] += a.max(z);
        }
    }
    // ½|v|² − v₀·v with L v₀ = −c
    let v0 = -l.solve_lower_triangular(&o.c)?;
    Some(Transformed {
        problem: Problem {
            objective: Objective::diagonal(JointVector::<N>::repeat(1.0), -v0),
            bounds: Bounds { lower, upper },
            rows,
        },
        back,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    use approx::assert_relative_eq;

    /// The cost, every row and every bound read the same at u and at its v.
    #[test]
    fn the_transformed_problem_is_the_same_problem() {
        let j = SMatrix::<f64, 7, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.37).sin());
        let mut g = RowSVector::<f64, 7>::zeros();
        g[2] = 1.0;
        g[5] = -0.5;
        let problem = Problem {
            objective: Objective {
                h_diag: JointVector::repeat(0.3),
                c: JointVector::from_fn(|i, _| i as f64 - 3.0),
                h_dense: Some(j.transpose() * j),
            },
            bounds: Bounds {
                lower: JointVector::repeat(-0.4),
                upper: JointVector::repeat(0.6),
            },
            rows: vec![Row { g, h: 0.1 }],
        };
        let t = transform(&problem).expect("positive definite");
        let u = JointVector::from_fn(|i, _| 0.1 * i as f64 - 0.3);
        let v = problem
            .objective
            .hessian()
            .cholesky()
            .expect("positive definite")
            .l()
            .transpose()
            * u;
        assert_relative_eq!(t.u(&v), u, epsilon = 1e-12);
        let cost = |o: &Objective<7>, x: &JointVector| 0.5 * x.dot(&(o.hessian() * x)) + o.c.dot(x);
        let (cu, cv) = (cost(&problem.objective, &u), cost(&t.problem.objective, &v));
        assert_relative_eq!(cu, cv, epsilon = 1e-9);
        assert_eq!(t.problem.rows.len(), 1 + 2 * 7);
        for (r, &want) in t.problem.rows.iter().zip(
            [(g * u)[0]]
                .iter()
                .chain(&(0..7).flat_map(|k| [u[k], -u[k]]).collect::<Vec<_>>()),
        ) {
            assert_relative_eq!((r.g * v)[0], want, epsilon = 1e-12);
        }
        assert!(t.problem.bounds.contains(&v, 1e-12));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]
        /// A dense problem with active rows: `solve` (the transform, then the active set)
        /// finds clarabel's optimum of the untransformed problem, or both find none.
        #[test]
        fn solve_agrees_with_clarabel_on_dense_problems(
            seed in proptest::array::uniform32(-1.0f64..1.0),
            rows in proptest::collection::vec(
                (proptest::array::uniform7(-1.0f64..1.0), -0.3f64..0.3), 0..6),
        ) {
            use crate::qp::solve::{solve, solve_clarabel, Method, FEASIBILITY_TOL};
            let j = SMatrix::<f64, 6, 7>::from_fn(|r, c| seed[(r * 7 + c) % 32] * (1.0 + r as f64));
            let problem = Problem {
                objective: Objective {
                    h_diag: JointVector::repeat(0.3),
                    c: JointVector::from_fn(|i, _| 4.0 * seed[25 + i]),
                    h_dense: Some(j.transpose() * j),
                },
                bounds: Bounds {
                    lower: JointVector::repeat(-0.5),
                    upper: JointVector::repeat(0.8),
                },
                rows: rows
                    .iter()
                    .map(|(g, h)| Row { g: RowSVector::<f64, 7>::from_row_slice(g), h: *h })
                    .collect(),
            };
            let ours = solve(&problem).expect("well formed");
            let reference = solve_clarabel(&problem).filter(|u| problem.is_feasible(u, 1e-7));
            let o = &problem.objective;
            let cost = |u: &JointVector| 0.5 * u.dot(&(o.hessian() * u)) + o.c.dot(u);
            match (ours.method, reference) {
                (Method::Hold, None) => {}
                (Method::Hold, Some(r)) => proptest::prop_assert!(false, "held where clarabel found {r:?}"),
                (_, reference) => {
                    proptest::prop_assert!(problem.is_feasible(&ours.u, FEASIBILITY_TOL * 10.0), "infeasible");
                    if let Some(r) = reference {
                        proptest::prop_assert!(cost(&ours.u) <= cost(&r) + 1e-7, "cost {} vs {}", cost(&ours.u), cost(&r));
                    }
                }
            }
        }
    }

    #[test]
    fn a_singular_hessian_is_refused() {
        let problem = Problem {
            objective: Objective {
                h_diag: JointVector::zeros(),
                c: JointVector::zeros(),
                h_dense: Some(SMatrix::<f64, 7, 7>::from_element(1.0)),
            },
            bounds: Bounds {
                lower: JointVector::repeat(-1.0),
                upper: JointVector::repeat(1.0),
            },
            rows: vec![],
        };
        assert!(transform(&problem).is_none());
    }
}
