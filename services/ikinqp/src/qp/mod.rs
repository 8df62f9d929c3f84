//! The per-step QP, split like mink: cost terms return an [`Objective`] (diagonal H, c), each
//! limit returns bounds on u or constraint rows, and [`solve`] is separate from building.
//!
//! Decision variable: u, the joint velocity held over one step Δt (q_{k+1} = q_k + u Δt).
//! Problem: minimise ½ uᵀHu + cᵀu subject to lower ≤ u ≤ upper and G u ≤ h.

pub mod limits;
pub mod objective;
pub mod solve;

use nalgebra::RowSVector;

use crate::{DOF, JointVector};

/// A cost term or a sum of them: ½ uᵀ diag(h) u + cᵀ u. Every term here is separable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective {
    pub h_diag: JointVector,
    pub c: JointVector,
}

impl std::ops::Add for Objective {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            h_diag: self.h_diag + o.h_diag,
            c: self.c + o.c,
        }
    }
}

/// Box bounds on u from one limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub lower: JointVector,
    pub upper: JointVector,
}

impl Bounds {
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
        for i in 0..DOF {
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
    pub fn nearest_to_zero(&self) -> JointVector {
        self.lower
            .zip_map(&self.upper, |lo, hi| 0.0f64.clamp(lo, hi.max(lo)))
    }

    pub fn contains(&self, u: &JointVector, tol: f64) -> bool {
        (0..DOF).all(|i| u[i] >= self.lower[i] - tol && u[i] <= self.upper[i] + tol)
    }
}

/// One linear inequality g·u ≤ h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub g: RowSVector<f64, DOF>,
    pub h: f64,
}

/// The assembled QP of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub objective: Objective,
    pub bounds: Bounds,
    pub rows: Vec<Row>,
}

impl Problem {
    /// Every number finite and every box non-empty: the only problems `solve` is given.
    pub fn is_well_formed(&self) -> bool {
        let o = &self.objective;
        let b = &self.bounds;
        o.h_diag.iter().chain(o.c.iter()).all(|v| v.is_finite())
            && (0..DOF).all(|i| {
                b.lower[i].is_finite() && b.upper[i].is_finite() && b.lower[i] <= b.upper[i]
            })
            && self
                .rows
                .iter()
                .all(|r| r.h.is_finite() && r.g.iter().all(|v| v.is_finite()))
    }

    /// Does u satisfy every bound and row (within `tol`)?
    pub fn is_feasible(&self, u: &JointVector, tol: f64) -> bool {
        self.bounds.contains(u, tol) && self.rows.iter().all(|r| (r.g * u)[0] <= r.h + tol)
    }
}
