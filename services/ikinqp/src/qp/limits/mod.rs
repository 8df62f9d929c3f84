//! Hard limits of the per-step QP, one file each. Every limit keeps u = 0 feasible whenever the
//! current state satisfies it, so the QP is never infeasible from a safe state — except the
//! controller's reach (`tracking_model = "pd"`): with momentum the arm cannot stop in one step,
//! and the step then takes the reachable motion nearest to holding still.

pub mod collision;
pub mod controller_reach;
pub mod joint_position;
pub mod joint_velocity;
