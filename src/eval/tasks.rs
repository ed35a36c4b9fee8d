//! Evaluation tasks: assemblies composed from a catalogue as `Scene`s whose observed poses
//! are the ground truth (noise is added elsewhere, formats.md §5). The eight tasks of the
//! paper's Fig. 6 and four generality tasks on a second kit are hand-built; a seeded
//! generator makes large random assemblies for benchmarks.
//!
//! Only this module knows the kits' type and feature names. It looks every name up in the
//! catalogue it is given and fails with `TaskError` when one is missing, so a catalogue edit
//! surfaces here rather than as silently wrong ground truth.
//!
//! Parts are placed by *seating*: a plane of the new part is put onto a plane of a part
//! already placed (normals opposite, planes coincident), with a chosen point of the new part
//! over a chosen world point. Poses are composed from catalogue features rather than typed
//! in, so that every designed contact holds to rounding (far below 1e-9 mm).

pub use crate::geometry::collision;
mod kit1;
mod kit2;
mod random;

pub use kit1::paper_tasks;
pub use kit2::kit2_tasks;
pub use random::random_assembly;

use crate::catalog::{AxisFeature, Catalog, PartType, PlaneFeature};
use crate::geometry::Pose;
use crate::scene::{Scene, ScenePart, DEFAULT_SIGMA_R_DEG, DEFAULT_SIGMA_T_MM};
use nalgebra::{Point3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// One evaluation task: a named scene with ground truth on every part.
#[derive(Debug, Clone)]
pub struct Task {
    pub name: String,
    pub scene: Scene,
}

#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("the catalogue has no part type `{0}`")]
    MissingType(String),
    #[error("part type `{type_name}` has no plane `{feature}`")]
    MissingPlane { type_name: String, feature: String },
    #[error("part type `{type_name}` has no axis `{feature}`")]
    MissingAxis { type_name: String, feature: String },
    /// A placement the catalogue's geometry does not allow (say, a face that cannot be turned
    /// onto the support with the rotation asked for).
    #[error("task geometry: {0}")]
    Geometry(String),
    #[error(
        "random assembly: only {placed} of {requested} parts fitted after {attempts} attempts"
    )]
    Crowded {
        requested: usize,
        placed: usize,
        attempts: usize,
    },
}

/// A hand-built task's scene from a catalogue.
pub(crate) type BuildFn = fn(&Catalog) -> Result<Scene, TaskError>;

/// Builds named tasks in the order given.
pub(crate) fn build_all(
    catalog: &Catalog,
    builders: &[(&str, BuildFn)],
) -> Result<Vec<Task>, TaskError> {
    builders
        .iter()
        .map(|(name, build)| {
            Ok(Task {
                name: name.to_string(),
                scene: build(catalog)?,
            })
        })
        .collect()
}

/// Which point of the new part goes over the target point of a seating.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Anchor<'a> {
    Origin,
    /// The reference point of a named axis, so the axis passes through the target.
    Axis(&'a str),
}

/// A seating: `face` of the new part on `support_face` of part `support`, `anchor` over `at`
/// (the new part may slide along the support normal to reach the plane, nothing else).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Seat<'a> {
    pub face: &'a str,
    pub support: usize,
    pub support_face: &'a str,
    pub anchor: Anchor<'a>,
    pub at: Point3<f64>,
}

/// Collects the parts of one scene, with name look-ups that fail as `TaskError`.
pub(crate) struct Builder<'c> {
    pub catalog: &'c Catalog,
    pub parts: Vec<ScenePart>,
    counts: HashMap<String, usize>,
}

impl<'c> Builder<'c> {
    pub fn new(catalog: &'c Catalog) -> Self {
        Builder {
            catalog,
            parts: Vec::new(),
            counts: HashMap::new(),
        }
    }

    pub fn type_index(&self, name: &str) -> Result<usize, TaskError> {
        self.catalog
            .type_index(name)
            .ok_or_else(|| TaskError::MissingType(name.to_string()))
    }

    pub fn part_type(&self, name: &str) -> Result<&'c PartType, TaskError> {
        let catalog: &'c Catalog = self.catalog;
        Ok(&catalog.types[self.type_index(name)?])
    }

    /// Type of an already placed part.
    pub fn type_of(&self, part: usize) -> &'c PartType {
        let catalog: &'c Catalog = self.catalog;
        &catalog.types[self.parts[part].type_index]
    }

    pub fn pose(&self, part: usize) -> Pose {
        self.parts[part].world_from_part
    }

    pub fn add_fixed(&mut self, id: &str, type_name: &str, pose: Pose) -> Result<usize, TaskError> {
        self.push(id.to_string(), type_name, true, pose)
    }

    /// Adds a movable part with an id made of its type and a per-type counter (`cube_2`).
    pub fn add(&mut self, type_name: &str, pose: Pose) -> Result<usize, TaskError> {
        let k = self.counts.entry(type_name.to_string()).or_insert(0);
        *k += 1;
        let id = format!("{type_name}_{k}");
        self.push(id, type_name, false, pose)
    }

    /// Takes back the last part added (a rejected trial placement), its id number with it.
    pub fn pop(&mut self) {
        if let Some(p) = self.parts.pop() {
            if !p.fixed {
                if let Some(k) = self.counts.get_mut(&p.type_name) {
                    *k -= 1;
                }
            }
        }
    }

    fn push(
        &mut self,
        id: String,
        type_name: &str,
        fixed: bool,
        pose: Pose,
    ) -> Result<usize, TaskError> {
        let type_index = self.type_index(type_name)?;
        self.parts.push(ScenePart {
            id,
            type_name: type_name.to_string(),
            type_index,
            fixed,
            world_from_part: pose,
            sigma_t: DEFAULT_SIGMA_T_MM,
            sigma_r_deg: DEFAULT_SIGMA_R_DEG,
            truth: Some(pose),
        });
        Ok(self.parts.len() - 1)
    }

    /// World reference point of a named axis of a placed part.
    pub fn axis_point(&self, part: usize, axis: &str) -> Result<Point3<f64>, TaskError> {
        let a = find_axis(self.type_of(part), axis)?;
        Ok(self.pose(part) * a.point)
    }

    /// Pose of a part of type `type_name` with world rotation `rot`, seated as `seat` says.
    pub fn seat_pose(
        &self,
        type_name: &str,
        rot: UnitQuaternion<f64>,
        seat: Seat,
    ) -> Result<Pose, TaskError> {
        let ty = self.part_type(type_name)?;
        let face = find_plane(ty, seat.face)?;
        let support = find_plane(self.type_of(seat.support), seat.support_face)?;
        let world_from_support = self.pose(seat.support);
        let n_s = world_from_support.rotation * support.normal.into_inner();
        let h_s = n_s.dot(&(world_from_support * support.point).coords);
        let n_f = rot * face.normal.into_inner();
        if (n_f + n_s).norm() > 1e-9 {
            return Err(TaskError::Geometry(format!(
                "`{}.{}` turned by the rotation asked for does not face `{}.{}`",
                type_name, seat.face, self.parts[seat.support].id, seat.support_face
            )));
        }
        let anchor = match seat.anchor {
            Anchor::Origin => Point3::origin(),
            Anchor::Axis(name) => find_axis(ty, name)?.point,
        };
        let mut t = seat.at.coords - rot * anchor.coords;
        // Slide along the support normal only, so the anchor stays on any line through
        // `at` along that normal (a hole axis, typically).
        let lambda = h_s - n_s.dot(&(t + rot * face.point.coords));
        t += lambda * n_s;
        Ok(Pose::from_parts(Translation3::from(t), rot))
    }

    pub fn seat(
        &mut self,
        type_name: &str,
        rot: UnitQuaternion<f64>,
        seat: Seat,
    ) -> Result<usize, TaskError> {
        let pose = self.seat_pose(type_name, rot, seat)?;
        self.add(type_name, pose)
    }

    pub fn finish(self) -> Scene {
        Scene { parts: self.parts }
    }
}

pub(crate) fn find_plane<'t>(ty: &'t PartType, name: &str) -> Result<&'t PlaneFeature, TaskError> {
    ty.planes
        .iter()
        .find(|p| p.name == name)
        .ok_or_else(|| TaskError::MissingPlane {
            type_name: ty.name.clone(),
            feature: name.to_string(),
        })
}

pub(crate) fn find_axis<'t>(ty: &'t PartType, name: &str) -> Result<&'t AxisFeature, TaskError> {
    ty.axes
        .iter()
        .find(|a| a.name == name)
        .ok_or_else(|| TaskError::MissingAxis {
            type_name: ty.name.clone(),
            feature: name.to_string(),
        })
}

/// Rotation about world z by `deg` degrees.
pub(crate) fn yaw(deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians())
}

/// Rotation about an axis by `deg` degrees.
pub(crate) fn turn(axis: Unit<Vector3<f64>>, deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&axis, deg.to_radians())
}

/// The rotation taking part x, y, z to the given world directions (a right-handed basis of
/// exact unit vectors), so that quarter turns come out without trigonometric rounding.
pub(crate) fn basis(x: [f64; 3], y: [f64; 3], z: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_basis_unchecked(&[Vector3::from(x), Vector3::from(y), Vector3::from(z)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_maps_part_axes_where_asked() {
        let r = basis([0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]);
        assert!((r * Vector3::x() - Vector3::z()).norm() < 1e-15);
        assert!((r * Vector3::y() + Vector3::y()).norm() < 1e-15);
        assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-15);
    }
}
