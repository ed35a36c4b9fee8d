//! The gripper in the simulated cell: closing at a feeder picks a fresh part when the TCP
//! is at one of its grasps, opening places the held part where it is, and a held part is
//! exempt from collision with the standing parts it is colinear with (a shaft in its hole).

use super::{Held, PartReport, World, PICK_TOL_DEG, PICK_TOL_MM};
use crate::arm::collision::{CellCollider, HeldPart, PlacedPart};
use crate::catalog::{AxisFeature, PartType};
use crate::geometry::Pose;
use crate::plan::PoseRecord;

/// Two parts joined by a colinear relation at these poses: some axis of each lies on
/// some axis of the other (formats.md §4) within `COLINEAR_MM`. Such pairs are not checked
/// for collision (formats.md §1: a shaft in its hole).
const COLINEAR_MM: f64 = 0.1;

fn colinear(a: &PartType, pa: &Pose, b: &PartType, pb: &Pose) -> bool {
    let on_line =
        |samples: &[nalgebra::Point3<f64>], pose_s: &Pose, ax: &AxisFeature, pose_l: &Pose| {
            let p0 = pose_l * ax.point;
            let d = pose_l * ax.direction.into_inner();
            samples.iter().all(|s| {
                let w = pose_s * s;
                let v = w - p0;
                (v - d * v.dot(&d)).norm() <= COLINEAR_MM
            })
        };
    a.axes.iter().any(|x| {
        b.axes
            .iter()
            .any(|y| on_line(&x.samples, pa, y, pb) && on_line(&y.samples, pb, x, pa))
    })
}

impl World {
    pub(super) fn attach_at_feeder(&mut self) {
        let tool0_from_tcp = self.tool;
        let world_from_tcp = self.world_from_tcp(&self.joints, &tool0_from_tcp);
        for f in &self.cell.feeders {
            let Some(ty) = self
                .cell
                .catalog
                .types
                .iter()
                .find(|t| t.name == f.part_type)
            else {
                continue;
            };
            // The planner's grasps: each catalogue grasp, its half turn and its turns by
            // the part's symmetries.
            for (_, part_from_tcp, width) in
                crate::plan::grasp_variants(ty, self.cell.max_opening_mm)
            {
                let want = f.world_from_part * part_from_tcp;
                let d = want.inverse() * world_from_tcp;
                if d.translation.vector.norm() <= PICK_TOL_MM
                    && d.rotation.angle().to_degrees() <= PICK_TOL_DEG
                {
                    let n = self.counters.entry(ty.name.clone()).or_insert(0);
                    *n += 1;
                    let id = format!("{}_{}", ty.name, n);
                    let tcp_from_part = world_from_tcp.inverse() * f.world_from_part;
                    let solids = HeldPart::new(&id, ty, &tcp_from_part.inverse());
                    self.held = Some(Held {
                        id,
                        part_type: ty.name.clone(),
                        tcp_from_part,
                        solids,
                        width,
                    });
                    return;
                }
            }
        }
    }

    pub(super) fn release(&mut self) {
        let Some(h) = self.held.take() else { return };
        let tool0_from_tcp = self.tool;
        let world_from_part = self.world_from_tcp(&self.joints, &tool0_from_tcp) * h.tcp_from_part;
        if let Some(ty) = self
            .cell
            .catalog
            .types
            .iter()
            .find(|t| t.name == h.part_type)
        {
            self.cell
                .collider
                .place(PlacedPart::new(&h.id, ty, &world_from_part));
        }
        self.standing
            .push((h.id.clone(), h.part_type.clone(), world_from_part));
        self.parts.push(PartReport {
            id: h.id,
            part_type: h.part_type,
            pose: PoseRecord::from_pose(&world_from_part),
            held: false,
        });
    }

    /// Before a motion ending with the TCP at `world_from_tcp_end`: exempt the held part
    /// from the standing parts it is colinear with there (it is going into their hole).
    pub(super) fn update_exemptions(&mut self, world_from_tcp_end: &Pose) {
        let mut pairs = Vec::new();
        if let Some(h) = &self.held {
            let find = |n: &str| self.cell.catalog.types.iter().find(|t| t.name == n);
            if let Some(ht) = find(&h.part_type) {
                let hp = world_from_tcp_end * h.tcp_from_part;
                for (id, ty, pose) in &self.standing {
                    if let Some(st) = find(ty) {
                        if colinear(ht, &hp, st, pose) {
                            pairs.push((h.id.clone(), id.clone()));
                        }
                    }
                }
            }
        }
        if pairs != self.exempt {
            let c = &self.cell.collider;
            self.cell.collider = CellCollider::new(
                c.robot.clone(),
                c.world_from_base,
                c.table,
                c.gripper.clone(),
                c.placed.clone(),
                &pairs,
            );
            self.exempt = pairs;
        }
    }
}
