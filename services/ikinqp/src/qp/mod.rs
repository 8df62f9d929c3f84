//! The per-step QP, split like mink: cost terms return an [`Objective`] (H, c), each limit
//! returns bounds on u or constraint rows, and [`solve`] is separate from building.
//!
//! Decision variable: u, the joint velocity held over one step Δt (q_{k+1} = q_k + u Δt).
//! Problem: minimise ½ uᵀHu + cᵀu subject to lower ≤ u ≤ upper and G u ≤ h.

pub mod active_set;
pub mod dense;
pub mod limits;
pub mod objective;
pub mod solve;

use nalgebra::{Cholesky, RowSVector, SMatrix};

use crate::JointVector;

/// A cost term or a sum of them: ½ uᵀ (diag(h_diag) + h_dense) u + cᵀ u. The joint-space
/// terms are separable (h_dense none); a task-space term (the end effector's pose) couples the
/// joints through its Jacobian, and its problem is solved in coordinates where it is not
/// ([`dense`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective<const N: usize = 7> {
    pub h_diag: JointVector<N>,
    pub c: JointVector<N>,
    pub h_dense: Option<SMatrix<f64, N, N>>,
}

impl<const N: usize> std::ops::Add for Objective<N> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        let h_dense = match (self.h_dense, o.h_dense) {
            (Some(a), Some(b)) => Some(a + b),
            (a, b) => a.or(b),
        };
        Self {
            h_diag: self.h_diag + o.h_diag,
            c: self.c + o.c,
            h_dense,
        }
    }
}

impl<const N: usize> Objective<N> {
    /// A separable term ½ uᵀ diag(h_diag) u + cᵀ u.
    pub fn diagonal(h_diag: JointVector<N>, c: JointVector<N>) -> Self {
        Self {
            h_diag,
            c,
            h_dense: None,
        }
    }

    /// The whole Hessian, diag(h_diag) + h_dense.
    pub fn hessian(&self) -> SMatrix<f64, N, N> {
        SMatrix::from_diagonal(&self.h_diag) + self.h_dense.unwrap_or_else(SMatrix::zeros)
    }

    /// The unconstrained minimiser −H⁻¹c; None where H is not positive definite.
    pub fn minimiser(&self) -> Option<JointVector<N>> {
        match self.h_dense {
            None => {
                (self.h_diag.iter().all(|&h| h > 0.0)).then(|| -self.c.component_div(&self.h_diag))
            }
            Some(_) => Cholesky::new(self.hessian()).map(|l| -l.solve(&self.c)),
        }
    }
}

/// Box bounds on u from one limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds<const N: usize = 7> {
    pub lower: JointVector<N>,
    pub upper: JointVector<N>,
}

impl<const N: usize> Bounds<N> {
    /// Intersection of two boxes.
    pub fn intersect(&self, o: &Self) -> Self {
        Self {
            lower: self.lower.sup(&o.lower),
            upper: self.upper.inf(&o.upper),
        }
    }

    /// Intersection with what the arm can physically do in the step (`reach`); a joint whose
    /// two ranges do not overlap takes the reachable value nearest to the other range.
    pub fn intersect_reach(&self, reach: &Self) -> Self {
        let mut out = self.intersect(reach);
        for i in 0..N {
            if out.lower[i] > out.upper[i] {
                let v = if reach.upper[i] < self.lower[i] {
                    reach.upper[i]
                } else {
                    reach.lower[i]
                };
                out.lower[i] = v;
                out.upper[i] = v;
            }
        }
        out
    }

    /// The point of the box nearest to u = 0: holding still, or braking as hard as possible.
    pub fn nearest_to_zero(&self) -> JointVector<N> {
        self.lower
            .zip_map(&self.upper, |lo, hi| 0.0f64.clamp(lo, hi.max(lo)))
    }

    pub fn contains(&self, u: &JointVector<N>, tol: f64) -> bool {
        (0..N).all(|i| u[i] >= self.lower[i] - tol && u[i] <= self.upper[i] + tol)
    }
}

/// One linear inequality g·u ≤ h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row<const N: usize = 7> {
    pub g: RowSVector<f64, N>,
    pub h: f64,
}

/// What one limit contributes to a step's QP (mink's `compute_qp_inequalities`, in the two
/// shapes this QP has).
#[derive(Debug, Clone, PartialEq)]
pub enum Constraint<const N: usize = 7> {
    /// A box on u, intersected with the others.
    Bounds(Bounds<N>),
    /// What the arm can physically do in the step: intersected last, and where it does not
    /// overlap the other boxes it wins (see [`Bounds::intersect_reach`]).
    Reach(Bounds<N>),
    /// Linear inequalities g·u ≤ h.
    Rows(Vec<Row<N>>),
}

/// The assembled QP of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem<const N: usize = 7> {
    pub objective: Objective<N>,
    pub bounds: Bounds<N>,
    pub rows: Vec<Row<N>>,
}

impl<const N: usize> Problem<N> {
    /// The QP of an objective and its limits, stacked in one pass.
    pub fn new(objective: Objective<N>, limits: impl IntoIterator<Item = Constraint<N>>) -> Self {
        let mut bounds = Bounds {
            lower: JointVector::<N>::repeat(f64::NEG_INFINITY),
            upper: JointVector::<N>::repeat(f64::INFINITY),
        };
        let mut reach = Vec::new();
        let mut rows = Vec::new();
        for limit in limits {
            match limit {
                Constraint::Bounds(b) => bounds = bounds.intersect(&b),
                Constraint::Reach(b) => reach.push(b),
                Constraint::Rows(r) => rows.extend(r),
            }
        }
        for r in &reach {
            bounds = bounds.intersect_reach(r);
        }
        Self {
            objective,
            bounds,
            rows,
        }
    }

    /// Every number finite and every box non-empty: the only problems `solve` is given.
    pub fn is_well_formed(&self) -> bool {
        let o = &self.objective;
        let b = &self.bounds;
        o.h_diag.iter().chain(o.c.iter()).all(|v| v.is_finite())
            && o.h_dense.is_none_or(|h| h.iter().all(|v| v.is_finite()))
            && (0..N).all(|i| {
                b.lower[i].is_finite() && b.upper[i].is_finite() && b.lower[i] <= b.upper[i]
            })
            && self
                .rows
                .iter()
                .all(|r| r.h.is_finite() && r.g.iter().all(|v| v.is_finite()))
    }

    /// Does u satisfy every bound and row (within `tol`)?
    pub fn is_feasible(&self, u: &JointVector<N>, tol: f64) -> bool {
        self.bounds.contains(u, tol) && self.rows.iter().all(|r| (r.g * u)[0] <= r.h + tol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    const DOF: usize = 7;

    fn boxed(lo: f64, hi: f64) -> Bounds {
        Bounds {
            lower: JointVector::repeat(lo),
            upper: JointVector::repeat(hi),
        }
    }

    /// Boxes intersect in any order, the reach is applied last and wins where it does not
    /// overlap them, rows from every limit are kept.
    #[test]
    fn limits_stack_into_one_problem() {
        let row = Row {
            g: RowSVector::<f64, DOF>::repeat(1.0),
            h: 0.5,
        };
        let objective = Objective::diagonal(JointVector::repeat(1.0), JointVector::zeros());
        let p = Problem::new(
            objective,
            [
                Constraint::Reach(boxed(2.0, 3.0)),
                Constraint::Bounds(boxed(-1.0, 1.0)),
                Constraint::Rows(vec![row]),
                Constraint::Bounds(boxed(-0.5, 2.0)),
                Constraint::Rows(vec![row, row]),
            ],
        );
        assert_eq!(p.rows.len(), 3);
        // [-0.5, 1] and the reach [2, 3] do not overlap: the reachable value nearest to them.
        assert_eq!(p.bounds, boxed(2.0, 2.0));
        let q = Problem::new(
            objective,
            [
                Constraint::Bounds(boxed(-1.0, 1.0)),
                Constraint::Reach(boxed(0.5, 3.0)),
            ],
        );
        assert_eq!(q.bounds, boxed(0.5, 1.0));
    }
}
