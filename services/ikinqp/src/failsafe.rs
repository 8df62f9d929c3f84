//! The failsafe target (the paper's Appendix, "Deriving Failsafe Joint Positions"): when the
//! start is inside the buffer, head for the last safe configuration if it is itself safe and
//! within limits, else the preset pose above the third of the table the gripper is over.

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
}
