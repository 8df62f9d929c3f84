//! One value per joint, held inline: a trajectory point's vectors without an allocation each.

use serde::{Serialize, Serializer};

use crate::JointVector;

/// The most joints a point can hold (the shipped arms have 6 or 7, a model 3 to 7; see [`crate::any`]).
pub const MAX_JOINTS: usize = 8;

/// One value per joint of an arm of up to [`MAX_JOINTS`] joints. It reads as the slice of its
/// values and serializes as that list.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joints {
    values: [f64; MAX_JOINTS],
    len: usize,
}

impl Joints {
    /// The values of `v` (N joints; N above [`MAX_JOINTS`] does not compile).
    pub fn of<const N: usize>(v: &JointVector<N>) -> Self {
        const { assert!(N <= MAX_JOINTS, "more joints than a point holds") };
        let mut values = [0.0; MAX_JOINTS];
        values[..N].copy_from_slice(v.as_slice());
        Self { values, len: N }
    }
}

impl std::ops::Deref for Joints {
    type Target = [f64];

    fn deref(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

impl Serialize for Joints {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_writes_as_the_values() {
        let v = JointVector::<6>::from_column_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let j = Joints::of(&v);
        assert_eq!(&*j, v.as_slice());
        assert_eq!(
            serde_json::to_string(&j).expect("serializes"),
            "[1.0,2.0,3.0,4.0,5.0,6.0]"
        );
    }
}
