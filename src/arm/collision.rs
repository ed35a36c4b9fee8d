//! Collision checking of the arm in its cell by the rules of formats.md §1: solids are
//! solid, penetration below 0.5 mm is contact (not a collision), two parts joined by a
//! recognised colinear relation are not checked against each other, and the part held by
//! the gripper is not checked against the fingers holding it.
//!
//! Bodies: the table, the placed parts (catalogue shapes at world poses), the robot's links
//! (URDF collision solids), the gripper (body and two fingers, placed by the opening), and
//! the held part. Checked pairs: links, gripper and held part against the table and the
//! placed parts; gripper and held part against links up to axis 4; links against links two
//! or more joints apart. The base link is mounted on the table and not checked against it;
//! placed parts are not checked against each other (they are the demonstrated assembly).
//! Exact depths come from parry3d; a bounding-sphere test skips far pairs first.

use super::robot::Robot;
use crate::catalog::PartType;
use crate::geometry::solid::{part_solids, penetration, Solid, SolidKind, CONTACT_MM};
use crate::geometry::Pose;
use nalgebra::{Point3, Vector3};
use std::collections::HashSet;

/// The gripper: a body fixed on the flange and two fingers that close along TCP y.
#[derive(Debug, Clone)]
pub struct GripperGeometry {
    pub tool0_from_tcp: Pose,
    /// Body solids in tool0 coordinates.
    pub body: Vec<Solid>,
    /// Finger extents: x across (TCP x), thickness along TCP y, length along TCP z, mm.
    pub finger_width: f64,
    pub finger_thickness: f64,
    pub finger_length: f64,
    /// How far the finger tips reach past the TCP along TCP z, mm.
    pub finger_tip_past_tcp: f64,
    pub max_opening: f64,
}

impl GripperGeometry {
    /// The two fingers in TCP coordinates at this opening (inner faces ±opening/2 on y).
    pub fn fingers(&self, opening: f64) -> [Solid; 2] {
        let half = Vector3::new(
            self.finger_width / 2.0,
            self.finger_thickness / 2.0,
            self.finger_length / 2.0,
        );
        let y = opening / 2.0 + self.finger_thickness / 2.0;
        let z = self.finger_tip_past_tcp - self.finger_length / 2.0;
        [y, -y].map(|y| Solid {
            kind: SolidKind::Box { half },
            pose: Pose::translation(0.0, y, z),
        })
    }
}

/// A part in the cell, at its world pose.
#[derive(Debug, Clone)]
pub struct PlacedPart {
    pub id: String,
    /// World solids.
    pub solids: Vec<Solid>,
}

impl PlacedPart {
    pub fn new(id: &str, ty: &PartType, world_from_part: &Pose) -> PlacedPart {
        PlacedPart {
            id: id.to_string(),
            solids: part_solids(ty)
                .into_iter()
                .map(|s| Solid {
                    kind: s.kind,
                    pose: world_from_part * s.pose,
                })
                .collect(),
        }
    }
}

/// The part the gripper holds: its solids in TCP coordinates (`tcp_from_part * shape`).
#[derive(Debug, Clone)]
pub struct HeldPart {
    pub id: String,
    pub tcp_solids: Vec<Solid>,
}

impl HeldPart {
    pub fn new(id: &str, ty: &PartType, part_from_tcp: &Pose) -> HeldPart {
        let tcp_from_part = part_from_tcp.inverse();
        HeldPart {
            id: id.to_string(),
            tcp_solids: part_solids(ty)
                .into_iter()
                .map(|s| Solid {
                    kind: s.kind,
                    pose: tcp_from_part * s.pose,
                })
                .collect(),
        }
    }
}

/// A colliding pair, named for messages: `link_3`, `gripper body`, `finger`, `table`,
/// `part cube1`, `held part screw1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pub a: String,
    pub b: String,
    pub depth_mm: f64,
    /// The id of the placed part in the pair, if one is.
    pub placed_part: Option<String>,
}

impl std::fmt::Display for Collision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "collision between {} and {} ({:.1} mm deep)",
            self.a, self.b, self.depth_mm
        )
    }
}

/// The cell as the collision checker sees it.
#[derive(Debug, Clone)]
pub struct CellCollider {
    pub robot: Robot,
    pub world_from_base: Pose,
    pub table: Solid,
    pub gripper: GripperGeometry,
    pub placed: Vec<PlacedPart>,
    /// Unordered part-id pairs joined by a colinear relation, stored sorted.
    exempt: HashSet<(String, String)>,
}

#[derive(Clone, Copy)]
enum Owner<'a> {
    Table,
    Link(usize),
    GripperBody,
    Finger,
    Held(&'a str),
    Placed(&'a str),
}

struct Body<'a> {
    owner: Owner<'a>,
    solid: Solid,
    centre: Point3<f64>,
    radius: f64,
}

impl<'a> Body<'a> {
    fn new(owner: Owner<'a>, solid: Solid) -> Body<'a> {
        Body {
            owner,
            centre: Point3::from(solid.pose.translation.vector),
            radius: solid.bounding_radius(),
            solid,
        }
    }
}

impl CellCollider {
    /// `colinear_pairs`: part ids joined by a recognised colinear relation.
    pub fn new(
        robot: Robot,
        world_from_base: Pose,
        table: Solid,
        gripper: GripperGeometry,
        placed: Vec<PlacedPart>,
        colinear_pairs: &[(String, String)],
    ) -> CellCollider {
        let exempt = colinear_pairs
            .iter()
            .map(|(a, b)| sorted_pair(a, b))
            .collect();
        CellCollider {
            robot,
            world_from_base,
            table,
            gripper,
            placed,
            exempt,
        }
    }

    /// Adds a part to the cell (after it has been released).
    pub fn place(&mut self, part: PlacedPart) {
        self.placed.push(part);
    }

    /// Removes a placed part by id (true when it was there).
    pub fn remove(&mut self, id: &str) -> bool {
        let before = self.placed.len();
        self.placed.retain(|p| p.id != id);
        before != self.placed.len()
    }

    pub fn is_exempt(&self, a: &str, b: &str) -> bool {
        self.exempt.contains(&sorted_pair(a, b))
    }

    fn name(&self, owner: Owner<'_>) -> String {
        match owner {
            Owner::Table => "table".into(),
            Owner::Link(i) => self.robot.link_names[i].clone(),
            Owner::GripperBody => "gripper body".into(),
            Owner::Finger => "gripper finger".into(),
            Owner::Held(id) => format!("held part {id}"),
            Owner::Placed(id) => format!("part {id}"),
        }
    }

    fn checked(&self, a: Owner<'_>, b: Owner<'_>) -> bool {
        use Owner::*;
        let jc = |i: usize| self.robot.link_joint_count(i);
        match (a, b) {
            (Table, Link(i)) | (Link(i), Table) => jc(i) > 0,
            (Link(i), Link(j)) => jc(i).abs_diff(jc(j)) >= 2,
            (Link(i), GripperBody | Finger | Held(_))
            | (GripperBody | Finger | Held(_), Link(i)) => jc(i) <= 4,
            (Held(_), Finger) | (Finger, Held(_)) => false,
            (Held(_), GripperBody) | (GripperBody, Held(_)) => true,
            (Held(h), Placed(p)) | (Placed(p), Held(h)) => !self.is_exempt(h, p),
            (Placed(_), Placed(_)) => false,
            (GripperBody | Finger, GripperBody | Finger) => false,
            (Table, Table) | (Held(_), Held(_)) => false,
            (Table, _) | (_, Table) => true,
            (Placed(_), _) | (_, Placed(_)) => true,
        }
    }

    /// The deepest colliding pair at these axis angles with the gripper open to `opening`
    /// mm and holding `held` (or nothing); None when free. Contact is not collision.
    pub fn check(
        &self,
        joints_deg: &[f64; 6],
        opening: f64,
        held: Option<&HeldPart>,
    ) -> Option<Collision> {
        let base_links = self.robot.link_poses_fast(joints_deg);
        let world_from_tool0 = self.world_from_base * base_links[self.robot.tool0_index()];
        let world_from_tcp = world_from_tool0 * self.gripper.tool0_from_tcp;

        let mut moving: Vec<Body<'_>> = Vec::with_capacity(16);
        for s in &self.robot.solids {
            let pose = self.world_from_base * base_links[s.link] * s.link_from_solid;
            moving.push(Body::new(Owner::Link(s.link), Solid { kind: s.kind, pose }));
        }
        for s in &self.gripper.body {
            let pose = world_from_tool0 * s.pose;
            moving.push(Body::new(Owner::GripperBody, Solid { kind: s.kind, pose }));
        }
        for s in self.gripper.fingers(opening) {
            let pose = world_from_tcp * s.pose;
            moving.push(Body::new(Owner::Finger, Solid { kind: s.kind, pose }));
        }
        if let Some(h) = held {
            for s in &h.tcp_solids {
                let pose = world_from_tcp * s.pose;
                moving.push(Body::new(Owner::Held(&h.id), Solid { kind: s.kind, pose }));
            }
        }
        let mut fixed: Vec<Body<'_>> = Vec::with_capacity(1 + self.placed.len() * 2);
        fixed.push(Body {
            owner: Owner::Table,
            solid: self.table,
            centre: Point3::from(self.table.pose.translation.vector),
            radius: self.table.bounding_radius(),
        });
        for p in &self.placed {
            for s in &p.solids {
                fixed.push(Body::new(Owner::Placed(&p.id), *s));
            }
        }

        let mut worst: Option<Collision> = None;
        let mut test = |a: &Body<'_>, b: &Body<'_>| {
            if (a.centre - b.centre).norm() > a.radius + b.radius + CONTACT_MM {
                return;
            }
            if let Some(d) = penetration(&a.solid, &b.solid) {
                if d > CONTACT_MM && worst.as_ref().is_none_or(|w| d > w.depth_mm) {
                    let placed_part = [a.owner, b.owner].iter().find_map(|o| match o {
                        Owner::Placed(id) => Some(id.to_string()),
                        _ => None,
                    });
                    worst = Some(Collision {
                        a: self.name(a.owner),
                        b: self.name(b.owner),
                        depth_mm: d,
                        placed_part,
                    });
                }
            }
        };
        for (i, a) in moving.iter().enumerate() {
            for b in &fixed {
                if self.checked(a.owner, b.owner) {
                    test(a, b);
                }
            }
            for b in &moving[i + 1..] {
                if self.checked(a.owner, b.owner) {
                    test(a, b);
                }
            }
        }
        worst
    }
}

fn sorted_pair(a: &str, b: &str) -> (String, String) {
    if a <= b {
        (a.to_string(), b.to_string())
    } else {
        (b.to_string(), a.to_string())
    }
}
