//! Rigid-body geometry on nalgebra: SE(3) poses with the retraction the optimisers use, and
//! the residuals f of the two relation kinds (paper eq. 11 and 12) with their Jacobians.
//!
//! Tangent convention everywhere: δ = [δt; δθ], δt in world axes (mm), δθ in part axes (rad),
//! so that `retract(world_from_part, δ)` = (t + δt, R·Exp(δθ)) — the same split as the
//! observation noise of formats.md §5.

pub mod collision;
mod residual;
mod se3;
pub mod solid;

pub use residual::*;
pub use se3::*;

/// The two kinds of relation between part features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RelationKind {
    Coplanar,
    Colinear,
}

impl RelationKind {
    pub fn as_str(self) -> &'static str {
        match self {
            RelationKind::Coplanar => "coplanar",
            RelationKind::Colinear => "colinear",
        }
    }
}
