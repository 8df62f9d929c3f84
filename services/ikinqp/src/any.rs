//! A corrector for whatever joint count a model has. The library is generic over the joint
//! count N (fixed-size vectors and QPs, no allocation in the step loop); a model read at run
//! time picks N here, from its URDF's chain. The joint counts served are [`JOINT_COUNTS`]
//! (6: the UR5e's kind; 7: the Kinova Gen3, the Franka Panda, the IIWA).

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::model::{ModelFiles, RobotModel};
use crate::{Corrector, Params};

/// The joint counts a model may have.
pub const JOINT_COUNTS: [usize; 2] = [6, 7];

/// A corrector of some joint count (shared: cloning it is cheap).
#[derive(Debug, Clone)]
pub enum AnyCorrector {
    Six(Arc<Corrector<6>>),
    Seven(Arc<Corrector<7>>),
}

/// `$body` with `$c` bound to the corrector of whatever joint count `$any` has.
#[macro_export]
macro_rules! with_corrector {
    ($any:expr, $c:ident => $body:expr) => {
        match $any {
            $crate::any::AnyCorrector::Six($c) => $body,
            $crate::any::AnyCorrector::Seven($c) => $body,
        }
    };
}

impl AnyCorrector {
    /// The corrector of a model's files, its joint count read from the URDF.
    pub fn from_files(files: &ModelFiles) -> Result<Self> {
        match files.joint_count()? {
            6 => Ok(Self::Six(Arc::new(Corrector::new(
                RobotModel::from_files(files)?,
            )?))),
            7 => Ok(Self::Seven(Arc::new(Corrector::new(
                RobotModel::from_files(files)?,
            )?))),
            n => Err(Error::Model(format!(
                "the URDF's arm has {n} joints; supported: {JOINT_COUNTS:?}"
            ))),
        }
    }

    /// A shipped model's name or a model directory (see [`ModelFiles::load`]).
    pub fn load(spec: &str) -> Result<Self> {
        Self::from_files(&ModelFiles::load(spec)?)
    }

    /// The default shipped model.
    pub fn shipped() -> Result<Self> {
        Self::load(crate::model::shipped_names()[0])
    }

    /// The arm's joint count.
    pub fn dof(&self) -> usize {
        with_corrector!(self, c => c.model().joints.len())
    }

    pub fn default_params(&self) -> Params {
        with_corrector!(self, c => c.default_params())
    }
}
