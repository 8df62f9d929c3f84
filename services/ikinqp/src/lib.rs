//! iKinQP: the inverse-kinematics quadratic-program safety corrector, as a pure library.
//!
//! Given the arm's state and the joint target a policy proposes, [`Corrector::correct`] returns a
//! short trajectory (m = t1/Δt + 1 points) that tracks the proposal as closely as possible while
//! staying a buffer away from the table, the obstacles and the arm itself, inside joint position
//! and velocity limits. Every returned point is re-checked with exact distances and carries its
//! minimum distance. No I/O, no clocks: numbers in, numbers out.
//!
//! Layout: [`model`] (robot from URDF + scene JSON), [`kinematics`] (FK, point Jacobians),
//! [`geometry`] (shapes and exact distances), [`motion`] (moving obstacles: their assumption and
//! enclosures, SAFE-14), [`clearance`] (the robot's exact clearance at a
//! configuration), [`scene`] (obstacles), [`reference`] (spline), [`qp`] (objective + one file
//! per limit + solve), [`correct`] (the rollout), [`verify`] (each step's exact check and its shrinks),
//! [`failsafe`] (its target), [`json`] (the request and reply as `ikq-corrector solve` speaks them),
//! [`params`] (the one parameter list).

pub mod any;
pub mod clearance;
pub mod correct;
pub mod detour;
pub mod error;
pub mod failsafe;
pub mod geometry;
pub mod joints;
pub mod json;
pub mod kinematics;
pub mod model;
pub mod motion;
pub mod params;
pub mod pose;
pub mod qp;
pub mod reference;
pub mod scene;
pub mod shield;
pub mod verify;

pub use any::AnyCorrector;
pub use correct::{Correction, Corrector, Point, Request, Status, Target};
pub use error::{Error, Result};
pub use joints::Joints;
pub use model::RobotModel;
/// The linear algebra the types are made of, for callers that build them.
pub use nalgebra;
pub use params::Params;
pub use pose::Proposal;
pub use scene::{Obstacle, ObstacleRecord, Scene, SceneRecord, Shape};
pub use shield::{ShieldAction, ShieldDecision, ShieldRequest};

/// A joint-space vector (positions in rad, velocities in rad/s) of an arm with N joints (the
/// model's; 7 where none is named).
pub type JointVector<const N: usize = 7> = nalgebra::SVector<f64, N>;
