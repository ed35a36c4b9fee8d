//! What a part's declared symmetries mean for poses: the finite group of turns they
//! generate, and the distance between two poses of a part that looks the same under
//! them. The planner places a part at whichever equivalent pose its gripper can reach;
//! the vision's and the station's judges compare poses up to these turns.

use super::PartType;
use crate::geometry::Pose;
use nalgebra::{UnitQuaternion, Vector3};

impl PartType {
    /// Every turn of the group the discrete symmetries generate, identity first (a
    /// continuous symmetry contributes none: see `symmetric_error`).
    pub fn symmetry_turns(&self) -> Vec<UnitQuaternion<f64>> {
        let gens: Vec<UnitQuaternion<f64>> = self
            .symmetries
            .iter()
            .filter(|s| s.order > 0)
            .map(|s| {
                UnitQuaternion::from_axis_angle(&s.axis, std::f64::consts::TAU / s.order as f64)
            })
            .collect();
        let mut group = vec![UnitQuaternion::identity()];
        let mut i = 0;
        while i < group.len() && group.len() < 200 {
            for g in &gens {
                let c = group[i] * g;
                if group.iter().all(|e| e.angle_to(&c) > 1e-6) {
                    group.push(c);
                }
            }
            i += 1;
        }
        group
    }

    /// Translation (mm) and the smallest rotation (degrees) between `a` and `b` over the
    /// part's symmetries; about a continuous symmetry's axis only where it points counts.
    pub fn symmetric_error(&self, a: &Pose, b: &Pose) -> (f64, f64) {
        let dt = (a.translation.vector - b.translation.vector).norm();
        let continuous: Option<Vector3<f64>> = self
            .symmetries
            .iter()
            .find(|s| s.order == 0)
            .map(|s| s.axis.into_inner());
        let best = self
            .symmetry_turns()
            .iter()
            .map(|g| {
                let d = a.rotation.inverse() * b.rotation * g;
                match &continuous {
                    Some(ax) => (d * ax).angle(ax),
                    None => d.angle(),
                }
            })
            .fold(f64::INFINITY, f64::min);
        (dt, best.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use crate::catalog::parse_catalog;
    use crate::geometry::Pose;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn the_kit_groups_and_a_flipped_stick_is_the_same_stick() {
        let cat = parse_catalog(include_str!("../../config/parts.toml"), "parts.toml").unwrap();
        let ty = |n: &str| &cat.types[cat.type_index(n).unwrap()];
        assert_eq!(ty("cube").symmetry_turns().len(), 24);
        assert_eq!(ty("stick3").symmetry_turns().len(), 4);
        assert_eq!(ty("screw").symmetry_turns().len(), 1);
        let at = Pose::from_parts(
            Translation3::new(10.0, 0.0, 5.0),
            UnitQuaternion::identity(),
        );
        let flip = Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let (dt, dr) = ty("stick3").symmetric_error(&at, &(at * flip));
        assert!(dt < 1e-9 && dr < 1e-6, "{dt} {dr}");
        // A screw turned upside down is not the same screw.
        let (_, dr) = ty("screw").symmetric_error(&at, &(at * flip));
        assert!((dr - 180.0).abs() < 1e-6, "{dr}");
    }
}
