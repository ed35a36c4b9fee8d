//! Solids and their contact: the boxes, cylinders, capsules and spheres that a catalogue
//! part or a robot link occupies, and the exact distance between two of them (parry3d).
//! Shared by the inference, which checks that its answer's parts do not sink into each
//! other or float (`infer::solids`), and the arm's collision check (`arm::collision`);
//! it lives here so that neither depends on the other.

use crate::catalog::{PartType, ShapeKind};
use crate::convert;
use crate::geometry::Pose;
use nalgebra::Vector3;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};

/// The shape of a solid, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolidKind {
    /// Half extents, mm.
    Box {
        half: Vector3<f64>,
    },
    /// Axis along the solid's z, centred.
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// Axis along z, `half_length` of the straight part, centred.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Sphere {
        radius: f64,
    },
}

/// Penetration up to this depth is contact (formats.md §1), mm.
pub const CONTACT_MM: f64 = 0.5;

/// A solid placed in some frame.
#[derive(Debug, Clone, Copy)]
pub struct Solid {
    pub kind: SolidKind,
    pub pose: Pose,
}

impl Solid {
    /// Radius of a sphere about the solid's origin that holds it.
    pub fn bounding_radius(&self) -> f64 {
        match self.kind {
            SolidKind::Box { half } => half.norm(),
            SolidKind::Cylinder {
                radius,
                half_length,
            } => (radius * radius + half_length * half_length).sqrt(),
            SolidKind::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            SolidKind::Sphere { radius } => radius,
        }
    }
}

/// The solids of a catalogue part type in part coordinates.
pub fn part_solids(ty: &PartType) -> Vec<Solid> {
    ty.shapes
        .iter()
        .map(|s| Solid {
            kind: match &s.kind {
                ShapeKind::Box { size } => SolidKind::Box { half: size / 2.0 },
                ShapeKind::Cylinder { radius, length } => SolidKind::Cylinder {
                    radius: *radius,
                    half_length: length / 2.0,
                },
            },
            pose: s.part_from_shape,
        })
        .collect()
}

/// A parry shape held by value (no allocation per query), with the pose that turns it
/// into ours.
enum ParryShape {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Capsule(Capsule),
    Ball(Ball),
}

impl ParryShape {
    fn new(kind: &SolidKind) -> ParryShape {
        match *kind {
            SolidKind::Box { half } => {
                ParryShape::Cuboid(Cuboid::new(convert::to_parry_vector(&half)))
            }
            SolidKind::Cylinder {
                radius,
                half_length,
            } => ParryShape::Cylinder(Cylinder::new(half_length, radius)),
            SolidKind::Capsule {
                radius,
                half_length,
            } => ParryShape::Capsule(Capsule::new_z(half_length, radius)),
            SolidKind::Sphere { radius } => ParryShape::Ball(Ball::new(radius)),
        }
    }

    fn shape(&self) -> &dyn Shape {
        match self {
            ParryShape::Cuboid(s) => s,
            ParryShape::Cylinder(s) => s,
            ParryShape::Capsule(s) => s,
            ParryShape::Ball(s) => s,
        }
    }

    fn pose(&self, ours: &Pose) -> parry3d_f64::math::Pose {
        match self {
            ParryShape::Cylinder(_) => convert::to_parry(&(ours * convert::parry_cylinder_fix())),
            _ => convert::to_parry(ours),
        }
    }
}

/// Penetration depth of two solids (> 0 overlapping), or None when apart or touching.
pub fn penetration(a: &Solid, b: &Solid) -> Option<f64> {
    signed_distance(a, b, 0.0).filter(|d| *d < 0.0).map(|d| -d)
}

/// Whether two solids touch: they overlap, or the gap between them is under `margin`.
pub fn touching(a: &Solid, b: &Solid, margin: f64) -> bool {
    signed_distance(a, b, margin).is_some()
}

/// The distance between two solids (negative overlapping), when under `margin`.
fn signed_distance(a: &Solid, b: &Solid, margin: f64) -> Option<f64> {
    let sa = ParryShape::new(&a.kind);
    let sb = ParryShape::new(&b.kind);
    match parry3d_f64::query::contact(
        &sa.pose(&a.pose),
        sa.shape(),
        &sb.pose(&b.pose),
        sb.shape(),
        margin,
    ) {
        Ok(Some(c)) => Some(c.dist),
        _ => None,
    }
}
