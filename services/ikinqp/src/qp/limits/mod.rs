//! Hard limits of the per-step QP, one file each. Every limit keeps u = 0 feasible whenever the
//! current state satisfies it, so the QP is never infeasible from a safe state.

pub mod collision;
pub mod joint_position;
pub mod joint_velocity;
