//! A corrector for whatever joint count a model has. The library is generic over the joint
//! count N (fixed-size vectors and QPs, no allocation in the step loop); a model read at run
//! time picks N here, from its URDF's chain. The joint counts served are [`JOINT_COUNTS`]
//! (3 to 5: small arms and test fixtures; 6: the UR5e's kind; 7: the Kinova Gen3, the Franka
//! Panda, the IIWA).

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::model::{ModelFiles, RobotModel};
use crate::{Corrector, Params};

/// The joint counts a model may have.
pub const JOINT_COUNTS: [usize; 5] = [3, 4, 5, 6, 7];

/// A corrector of some joint count (shared: cloning it is cheap).
#[derive(Debug, Clone)]
pub enum AnyCorrector {
    Three(Arc<Corrector<3>>),
    Four(Arc<Corrector<4>>),
    Five(Arc<Corrector<5>>),
    Six(Arc<Corrector<6>>),
    Seven(Arc<Corrector<7>>),
}

/// `$body` with `$c` bound to the corrector of whatever joint count `$any` has.
#[macro_export]
macro_rules! with_corrector {
    ($any:expr, $c:ident => $body:expr) => {
        match $any {
            $crate::any::AnyCorrector::Three($c) => $body,
            $crate::any::AnyCorrector::Four($c) => $body,
            $crate::any::AnyCorrector::Five($c) => $body,
            $crate::any::AnyCorrector::Six($c) => $body,
            $crate::any::AnyCorrector::Seven($c) => $body,
        }
    };
}

impl AnyCorrector {
    /// The corrector of a model's files, its joint count read from the URDF.
    pub fn from_files(files: &ModelFiles) -> Result<Self> {
        Self::from_files_with(files, true)
    }

    /// As [`Self::from_files`]; without the held tool where `tool` is false
    /// ([`RobotModel::without_tool`]).
    pub fn from_files_with(files: &ModelFiles, tool: bool) -> Result<Self> {
        fn model<const N: usize>(files: &ModelFiles, tool: bool) -> Result<Corrector<N>> {
            let m = RobotModel::<N>::from_files(files)?;
            Corrector::new(if tool { m } else { m.without_tool() })
        }
        match files.joint_count()? {
            3 => Ok(Self::Three(Arc::new(model(files, tool)?))),
            4 => Ok(Self::Four(Arc::new(model(files, tool)?))),
            5 => Ok(Self::Five(Arc::new(model(files, tool)?))),
            6 => Ok(Self::Six(Arc::new(model(files, tool)?))),
            7 => Ok(Self::Seven(Arc::new(model(files, tool)?))),
            n => Err(Error::Model(format!(
                "the URDF's arm has {n} joints; supported: {JOINT_COUNTS:?}"
            ))),
        }
    }

    /// A shipped model's name or a model directory (see [`ModelFiles::load`]).
    pub fn load(spec: &str) -> Result<Self> {
        Self::from_files(&ModelFiles::load(spec)?)
    }

    /// As [`Self::load`], with or without the held tool.
    pub fn load_with(spec: &str, tool: bool) -> Result<Self> {
        Self::from_files_with(&ModelFiles::load(spec)?, tool)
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
