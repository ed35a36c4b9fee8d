//! Oriented bounding boxes of catalogue shapes and their penetration depth: the inference's
//! contact prior (solids do not sink into each other), and the check that generated and
//! hand-built tasks are free of interpenetration.
//!
//! A cylinder is taken as its bounding box: conservative (it can report a collision of
//! round parts that only come close), never optimistic, which is the safe side for ground
//! truth.

use crate::catalog::{PartType, Shape, ShapeKind};
use crate::geometry::Pose;
use nalgebra::{Matrix3, Point3, Vector3};

/// A box in world coordinates: centre, unit axes as columns, half extents along them.
#[derive(Debug, Clone, Copy)]
pub struct Obb {
    pub center: Point3<f64>,
    pub axes: Matrix3<f64>,
    pub half: Vector3<f64>,
}

/// The world box of one shape of a part at `world_from_part`.
pub fn shape_obb(world_from_part: &Pose, shape: &Shape) -> Obb {
    let world_from_shape = world_from_part * shape.part_from_shape;
    let half = match &shape.kind {
        ShapeKind::Box { size } => size / 2.0,
        ShapeKind::Cylinder { radius, length } => Vector3::new(*radius, *radius, length / 2.0),
    };
    Obb {
        center: Point3::from(world_from_shape.translation.vector),
        axes: world_from_shape.rotation.to_rotation_matrix().into_inner(),
        half,
    }
}

/// The boxes of every shape of a part, in the type's shape order.
pub fn part_obbs(world_from_part: &Pose, ty: &PartType) -> Vec<Obb> {
    ty.shapes
        .iter()
        .map(|s| shape_obb(world_from_part, s))
        .collect()
}

/// Depth of interpenetration of two boxes: the smallest overlap of their projections over
/// the separating-axis candidates (the 3 + 3 face normals and 9 edge cross products), which
/// for convex polytopes is the depth of the shortest push that separates them. Zero for
/// faces in contact, negative when apart.
pub fn penetration(a: &Obb, b: &Obb) -> f64 {
    let d = b.center - a.center;
    let mut depth = f64::INFINITY;
    let mut test = |l: Vector3<f64>| {
        let ra: f64 = (0..3)
            .map(|i| a.half[i] * a.axes.column(i).dot(&l).abs())
            .sum();
        let rb: f64 = (0..3)
            .map(|i| b.half[i] * b.axes.column(i).dot(&l).abs())
            .sum();
        depth = depth.min(ra + rb - d.dot(&l).abs());
    };
    for i in 0..3 {
        test(a.axes.column(i).into_owned());
        test(b.axes.column(i).into_owned());
    }
    for i in 0..3 {
        for j in 0..3 {
            let c = a.axes.column(i).cross(&b.axes.column(j));
            // Parallel edges give no new direction; the face normals already cover them.
            if c.norm() > 1e-9 {
                test(c.normalize());
            }
        }
    }
    depth
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn cube_at(x: f64, y: f64, z: f64, yaw_deg: f64) -> Obb {
        let pose = Pose::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        );
        shape_obb(
            &pose,
            &Shape {
                kind: ShapeKind::Box {
                    size: Vector3::new(30.0, 30.0, 30.0),
                },
                part_from_shape: Pose::identity(),
            },
        )
    }

    #[test]
    fn touching_faces_have_zero_depth() {
        let d = penetration(&cube_at(0.0, 0.0, 0.0, 0.0), &cube_at(30.0, 0.0, 0.0, 0.0));
        assert!(d.abs() < 1e-12, "{d}");
    }

    #[test]
    fn overlap_and_gap_are_measured() {
        let d = penetration(&cube_at(0.0, 0.0, 0.0, 0.0), &cube_at(28.0, 5.0, 0.0, 0.0));
        assert!((d - 2.0).abs() < 1e-12, "{d}");
        let d = penetration(&cube_at(0.0, 0.0, 0.0, 0.0), &cube_at(33.0, 0.0, 0.0, 0.0));
        assert!((d + 3.0).abs() < 1e-12, "{d}");
    }

    #[test]
    fn rotated_corner_reaching_into_a_box() {
        // A cube turned 45° about z reaches 15·√2 from its centre along x.
        let reach = 15.0 * 2f64.sqrt();
        let d = penetration(
            &cube_at(0.0, 0.0, 0.0, 0.0),
            &cube_at(15.0 + reach - 1.0, 0.0, 0.0, 45.0),
        );
        assert!((d - 1.0).abs() < 1e-9, "{d}");
    }
}
