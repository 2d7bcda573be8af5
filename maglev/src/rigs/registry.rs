//! The rig kinds, listed once: code generic over [`Rig`] reaches the rig a
//! file describes through [`AnyRig::visit`].

use super::Rig;
use crate::rig::AnyRig;

/// Generic code to run on whichever rig a file describes.
pub trait RigVisitor {
    type Output;
    fn visit<R: Rig>(self, rig: R) -> Self::Output;
}

impl AnyRig {
    /// Runs `v` on this rig, as its own type.
    pub fn visit<V: RigVisitor>(self, v: V) -> V::Output {
        match self {
            AnyRig::Suspension(r) => v.visit(*r),
            AnyRig::PushPull(r) => v.visit(*r),
            AnyRig::Bearing(r) => v.visit(*r),
        }
    }
}
