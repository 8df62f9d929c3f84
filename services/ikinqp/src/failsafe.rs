//! The failsafe target (the paper's Appendix, "Deriving Failsafe Joint Positions"): when the
//! start is inside the buffer, head for the last safe configuration if it is itself safe and
//! within limits, else the preset pose above the third of the table the gripper is over; where
//! a moving obstacle put it there, away from that obstacle (SAFE-14).

use nalgebra::Isometry3;

use crate::JointVector;
use crate::correct::{Corrector, Request, Target};

impl<const N: usize> Corrector<N> {
    /// The failsafe target for a start inside the buffer.
    pub(crate) fn choose_failsafe(
        &self,
        req: &Request<N>,
        frames: &[Isometry3<f64>],
    ) -> (JointVector<N>, Target) {
        if let Some(goal) = self.moving_breach_retreat(req) {
            return (goal, Target::Retreat);
        }
        let buffer = req.params.buffer_m;
        if let Some(q) = req.q_last_safe
            && self.within_limits(&q, 0.0)
            && self.clearance(&q, &req.obstacles, buffer).min_distance_m >= buffer
        {
            return (q, Target::LastSafe);
        }
        let f = &self.model.failsafe;
        let y = frames[self.model.eef_link()].translation.vector.y - f.table_center_y_m;
        let third = f.table_width_m / 6.0;
        if y > third {
            (f.left, Target::PresetLeft)
        } else if y < -third {
            (f.right, Target::PresetRight)
        } else {
            (f.center, Target::PresetCenter)
        }
    }

    /// Inside the buffer because of a moving obstacle (the fixed world and the arm itself
    /// keep it): the failsafe's goal is then away from that obstacle ([`Self::retreat_goal`]),
    /// not a preset or the last safe pose, which may lie in its way.
    fn moving_breach_retreat(&self, req: &Request<N>) -> Option<JointVector<N>> {
        let p = &req.params;
        if !req.has_moving_obstacles() {
            return None;
        }
        let fixed = crate::geometry::fixed_shapes(&req.obstacles);
        if self.clearance(&req.q0, &fixed, p.buffer_m).min_distance_m < p.buffer_m {
            return None;
        }
        self.retreat_goal(req, &self.step_world(req, 0))
    }
}
