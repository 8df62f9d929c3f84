//! The failsafe target (the paper's Appendix, "Deriving Failsafe Joint Positions"): when the
//! start is inside the buffer, head for the last safe configuration if it is itself safe and
//! within limits, else the preset pose above the third of the table the gripper is over; where
//! a moving obstacle put it there, away from that obstacle (SAFE-14). A model with no table (an
//! arm exported from its own file: `table_width_m` 0) has no thirds: of its presets, the nearest
//! in joint space among those clear of the buffer now, else the clearest.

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
        if f.table_width_m == 0.0 {
            return self.preset_without_a_table(req);
        }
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

    /// With no table to divide (module docs): the preset nearest to q0 (the largest joint
    /// move) of those clear of the buffer against the request's obstacles, else the one with
    /// the most clearance; the centre one first where they tie.
    fn preset_without_a_table(&self, req: &Request<N>) -> (JointVector<N>, Target) {
        let f = &self.model.failsafe;
        let p = &req.params;
        let presets = [
            (f.center, Target::PresetCenter),
            (f.left, Target::PresetLeft),
            (f.right, Target::PresetRight),
        ];
        let scored = presets.map(|(q, target)| {
            let clear = self
                .clearance(&q, &req.obstacles, p.influence_m)
                .min_distance_m;
            (q, target, clear, (q - req.q0).amax())
        });
        // `min_by` keeps the first of equals: the centre one where they tie
        let nearest_safe = scored
            .iter()
            .filter(|s| s.2 >= p.buffer_m)
            .min_by(|a, b| a.3.total_cmp(&b.3));
        let best = nearest_safe.or_else(|| scored.iter().min_by(|a, b| b.2.total_cmp(&a.2)));
        best.map_or((f.center, Target::PresetCenter), |s| (s.0, s.1))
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
