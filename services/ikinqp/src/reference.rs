//! The reference the QP tracks: a cubic Hermite spline from (q0, q̇0) at t = 0 to (q1, q̇1) at
//! t1, or the constant target q1 when interpolation is off.

use crate::JointVector;

#[derive(Debug, Clone)]
pub struct Reference<const N: usize = 7> {
    q0: JointVector<N>,
    qd0: JointVector<N>,
    q1: JointVector<N>,
    qd1: JointVector<N>,
    t1_s: f64,
    interpolate: bool,
}

impl<const N: usize> Reference<N> {
    pub fn new(
        q0: JointVector<N>,
        qd0: JointVector<N>,
        q1: JointVector<N>,
        qd1: JointVector<N>,
        t1_s: f64,
        interpolate: bool,
    ) -> Self {
        Self {
            q0,
            qd0,
            q1,
            qd1,
            t1_s,
            interpolate,
        }
    }

    /// Reference position and velocity at time t (clamped to [0, t1]).
    pub fn at(&self, t_s: f64) -> (JointVector<N>, JointVector<N>) {
        if !self.interpolate {
            return (self.q1, JointVector::<N>::zeros());
        }
        let h = self.t1_s;
        let s = (t_s / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let q = self.q0 * h00 + self.qd0 * (h10 * h) + self.q1 * h01 + self.qd1 * (h11 * h);
        // d/dt = (1/h) d/ds
        let d00 = 6.0 * s2 - 6.0 * s;
        let d10 = 3.0 * s2 - 4.0 * s + 1.0;
        let d01 = -6.0 * s2 + 6.0 * s;
        let d11 = 3.0 * s2 - 2.0 * s;
        let qd = self.q0 * (d00 / h) + self.qd0 * d10 + self.q1 * (d01 / h) + self.qd1 * d11;
        (q, qd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    use approx::assert_relative_eq;

    #[test]
    fn spline_meets_both_ends_and_its_velocity_is_the_derivative() {
        let q0 = JointVector::from_element(0.1);
        let qd0 = JointVector::from_element(0.4);
        let q1 = JointVector::from_element(-0.2);
        let r = Reference::new(q0, qd0, q1, JointVector::zeros(), 0.5, true);
        let (a, va) = r.at(0.0);
        let (b, vb) = r.at(0.5);
        assert_relative_eq!(a, q0, epsilon = 1e-12);
        assert_relative_eq!(va, qd0, epsilon = 1e-12);
        assert_relative_eq!(b, q1, epsilon = 1e-12);
        assert_relative_eq!(vb, JointVector::zeros(), epsilon = 1e-12);
        let (t, h) = (0.17, 1e-6);
        let fd = (r.at(t + h).0 - r.at(t - h).0) / (2.0 * h);
        assert_relative_eq!(r.at(t).1, fd, epsilon = 1e-6);
    }
}
