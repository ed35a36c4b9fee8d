//! The planner: from a result (formats.md §3), the catalogue and the cell, the whole robot
//! program as a `Plan`. Pure: no I/O, no clock.
//!
//! Order: the demonstration's, each part after the parts its relations tie it to. A part
//! whose way in is blocked by a part placed before it (and not tied to it) is moved ahead of
//! that part and the plan is made again; otherwise the plan fails naming part, step and
//! reason. For each part every feeder of its type and every grasp (the catalogue's, turned
//! by the part's symmetries and by the gripper's half turn) is tried until one is reachable
//! and free at both ends: pick approach, pick, retract; transit; pre-insert offset along
//! the insertion direction, slow linear insertion, release, retract.

use super::direction::{insertion, Insertion};
use super::motion::{Mover, Why};
use super::types::*;
use crate::arm::collision::{CellCollider, HeldPart, PlacedPart};
use crate::arm::Robot;
use crate::catalog::{Catalog, PartType};
use crate::cell::CellConfig;
use crate::geometry::Pose;
use crate::scene::InferenceResult;
use std::collections::HashSet;

/// Why there is no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The inputs do not fit together (a type missing from the catalogue, no usable grasp
    /// for a type): bad input, not a planning failure.
    #[error("{0}")]
    Input(String),
    /// The cell configuration has no feeder for some of the result's types: bad input of
    /// the configuration's, which the caller names.
    #[error("{0}")]
    Feeder(String),
    #[error("part {part} ({part_type}), {step}: {reason}")]
    Part {
        part: String,
        part_type: String,
        step: String,
        reason: String,
    },
    #[error("{step}: {reason}")]
    Cell { step: String, reason: String },
}

/// Everything the planner reads.
pub struct PlanRequest<'a> {
    pub catalog: &'a Catalog,
    pub result: &'a InferenceResult,
    pub cell: &'a CellConfig,
    pub robot: &'a Robot,
    /// Demonstration name (becomes the RAPID module `Teach_<name>`).
    pub name: &'a str,
}

/// Plans the assembly; see the module comment for what is checked.
pub fn plan(req: &PlanRequest) -> Result<Plan, PlanError> {
    let cx = Cx::new(req)?;
    let movable: Vec<usize> = (0..req.result.parts.len())
        .filter(|&i| !req.result.parts[i].fixed)
        .collect();
    let mut order = movable.clone();
    let mut tried: HashSet<Vec<usize>> = HashSet::new();
    loop {
        tried.insert(order.clone());
        match cx.plan_in_order(&order) {
            Ok(steps) => return Ok(cx.assemble(steps)),
            Err(Failure {
                error,
                part,
                blocker,
            }) => {
                let (Some(p), Some(b)) = (part, blocker) else {
                    return Err(*error);
                };
                let Some(bi) = req.result.parts.iter().position(|x| x.id == b) else {
                    return Err(*error);
                };
                let (Some(pp), Some(bp)) = (
                    order.iter().position(|&x| x == p),
                    order.iter().position(|&x| x == bi),
                ) else {
                    return Err(*error);
                };
                if bp >= pp || cx.depends_on(p, bi, &order) {
                    return Err(*error);
                }
                let mut next = order.clone();
                next.remove(pp);
                next.insert(bp, p);
                if tried.contains(&next) {
                    return Err(*error);
                }
                order = next;
            }
        }
    }
}

struct Failure {
    error: Box<PlanError>,
    /// The part that failed and the placed part in its way, when reordering might help.
    part: Option<usize>,
    blocker: Option<String>,
}

/// One part's planned motions.
pub(super) struct PartSteps {
    pub(super) part: usize,
    pub(super) grasp: String,
    pub(super) insertion: Insertion,
    pub(super) targets: Vec<Target>,
    /// (kind, role, target name, speed) in order; grips as None.
    pub(super) moves: Vec<Option<(MoveKind, MotionRole, String, Speed)>>,
    pub(super) grips: Vec<bool>,
    /// Where the step ends: the place-retract pose.
    pub(super) end_pose: Pose,
}

/// Axis angles at (pre, target, retract) of a pick or a place.
pub(super) type Triple = ([f64; 6], [f64; 6], [f64; 6]);

/// The six TCP poses of one part's pick and place.
struct Ends {
    pick: Pose,
    pick_pre: Pose,
    pick_up: Pose,
    place: Pose,
    pre: Pose,
    up: Pose,
}

pub(super) struct Grasp {
    pub(super) name: String,
    pub(super) part_from_tcp: Pose,
    pub(super) width: f64,
}

/// A failed candidate: where it failed (a later stage ranks higher) and why.
#[derive(Clone)]
struct StageFail {
    rank: u8,
    step: &'static str,
    why: Why,
}

fn better(a: Option<StageFail>, b: StageFail) -> Option<StageFail> {
    match a {
        Some(a) if a.rank >= b.rank => Some(a),
        _ => Some(b),
    }
}

pub(super) struct Cx<'a> {
    pub(super) req: &'a PlanRequest<'a>,
    pub(super) mover: Mover<'a>,
    pub(super) types: Vec<&'a PartType>,
    pub(super) world_from_wobj: Pose,
}

fn tz(d: f64) -> Pose {
    Pose::translation(0.0, 0.0, d)
}

impl<'a> Cx<'a> {
    fn new(req: &'a PlanRequest<'a>) -> Result<Cx<'a>, PlanError> {
        let mut types = Vec::new();
        // Every type without a feeder at once: the operator adds them in one edit.
        let mut no_feeder: Vec<(&str, &str)> = Vec::new();
        // The first part without a usable grasp, told after the feeders (the whole list
        // of those is worth more than one grasp).
        let mut no_grasp: Option<String> = None;
        for p in &req.result.parts {
            let Some(t) = req.catalog.type_index(&p.type_name) else {
                return Err(PlanError::Input(format!(
                    "part {}: type `{}` is not in the catalogue",
                    p.id, p.type_name
                )));
            };
            let ty = &req.catalog.types[t];
            if !p.fixed {
                if !req.cell.feeders.iter().any(|f| f.part_type == p.type_name)
                    && !no_feeder.iter().any(|(t, _)| *t == p.type_name)
                {
                    no_feeder.push((&p.type_name, &p.id));
                }
                let open = req.cell.gripper.max_opening_mm;
                let narrowest = ty.grasps.iter().map(|g| g.width).reduce(f64::min);
                let problem = match narrowest {
                    None => Some(format!(
                        "part {} ({}): its type has no grasp in the catalogue (a \
                         [[part.grasp]] table)",
                        p.id, p.type_name
                    )),
                    Some(w) if w > open => Some(format!(
                        "part {} ({}): no grasp of its type fits the gripper's {open} mm \
                         opening (the narrowest is {w} mm)",
                        p.id, p.type_name
                    )),
                    Some(_) => None,
                };
                no_grasp = no_grasp.or(problem);
            }
            types.push(ty);
        }
        if !no_feeder.is_empty() {
            let list: Vec<String> = no_feeder
                .iter()
                .map(|(t, id)| format!("`{t}` (part {id})"))
                .collect();
            return Err(PlanError::Feeder(format!(
                "feeder: none for the type{} {}: add a [[feeder]] for each, with its `type` \
                 and the `pose` where a fresh part waits",
                if list.len() > 1 { "s" } else { "" },
                list.join(", ")
            )));
        }
        if let Some(m) = no_grasp {
            return Err(PlanError::Input(m));
        }
        let cell = req.cell;
        Ok(Cx {
            req,
            mover: Mover {
                robot: req.robot,
                base_from_world: cell.robot.world_from_base.inverse(),
                tcp_from_tool0: cell.gripper.tool0_from_tcp.inverse(),
                linear_step_mm: cell.motion.linear_step_mm,
                joint_step_deg: cell.motion.joint_step_deg,
            },
            types,
            world_from_wobj: cell.work_object.world_from_wobj,
        })
    }

    /// True when `part` is tied, directly or through parts before it in `order`, to `other`.
    fn depends_on(&self, part: usize, other: usize, order: &[usize]) -> bool {
        let parts = &self.req.result.parts;
        let tied = |a: usize, b: usize| {
            self.req.result.relations.iter().any(|r| {
                (r.a.part == parts[a].id && r.b.part == parts[b].id)
                    || (r.b.part == parts[a].id && r.a.part == parts[b].id)
            })
        };
        let pos = |x: usize| order.iter().position(|&y| y == x).unwrap_or(usize::MAX);
        let mut stack = vec![part];
        let mut seen = HashSet::new();
        while let Some(x) = stack.pop() {
            if !seen.insert(x) {
                continue;
            }
            for &y in order {
                if pos(y) < pos(x) && tied(x, y) {
                    if y == other {
                        return true;
                    }
                    stack.push(y);
                }
            }
        }
        false
    }

    fn collider(&self) -> CellCollider {
        self.req
            .cell
            .collider(self.req.robot, self.req.catalog, self.req.result)
            .expect("every type was checked against the catalogue")
    }

    fn plan_in_order(&self, order: &[usize]) -> Result<Vec<PartSteps>, Failure> {
        let cell = self.req.cell;
        let home = cell.robot.home_joints_deg;
        let mut collider = self.collider();
        let max_open = cell.gripper.max_opening_mm;
        let cell_fail = |step: &str, reason: String| Failure {
            error: Box::new(PlanError::Cell {
                step: step.to_string(),
                reason,
            }),
            part: None,
            blocker: None,
        };
        if let Some(i) = self.req.robot.first_joint_outside(&home) {
            return Err(cell_fail(
                "home",
                format!("joint {} at its limit ({}°)", i + 1, home[i]),
            ));
        }
        if let Some(c) = collider.check(&home, max_open, None) {
            return Err(cell_fail("home", c.to_string()));
        }
        let fixed: Vec<usize> = (0..self.req.result.parts.len())
            .filter(|&i| self.req.result.parts[i].fixed)
            .collect();
        let world_from_home = self.home_pose();
        let mut q_prev = home;
        let mut pose_prev = world_from_home;
        let mut steps = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            let present: Vec<usize> = fixed.iter().chain(&order[..k]).copied().collect();
            let part = &self.req.result.parts[i];
            let fail = |step: &str, why: Why| Failure {
                error: Box::new(PlanError::Part {
                    part: part.id.clone(),
                    part_type: part.type_name.clone(),
                    step: step.to_string(),
                    reason: why.reason,
                }),
                part: Some(i),
                blocker: why.blocker,
            };
            let ins = insertion(self.req.catalog, self.req.result, i, &present)
                .map_err(|r| fail("insertion direction", r.into()))?;
            let (s, q_end) = self
                .plan_part(&mut collider, k, i, ins, (&pose_prev, &q_prev))
                .map_err(|f| fail(f.step, f.why))?;
            collider.place(PlacedPart::new(
                &part.id,
                self.types[i],
                &part.world_from_part,
            ));
            pose_prev = s.end_pose;
            steps.push(s);
            q_prev = q_end;
        }
        let vias = self
            .mover
            .transit(
                &collider,
                (&pose_prev, &q_prev),
                (&world_from_home, &home),
                max_open,
                None,
                cell.motion.clearance_mm,
                false,
            )
            .map_err(|w| cell_fail("return home", w.reason))?
            .vias;
        let k = steps.len();
        if let Some(last) = steps.last_mut() {
            for (j, (p, q)) in vias.iter().enumerate() {
                let t = self.target(format!("p{k}_home_via{}", j + 1), p, q);
                last.moves.push(Some((
                    MoveKind::Joint,
                    MotionRole::Transit,
                    t.name.clone(),
                    cell.motion.transit,
                )));
                last.targets.push(t);
            }
        }
        Ok(steps)
    }

    /// Plans part `i` (the `k`-th placed) from `prev` (pose and axis angles); leaves
    /// `collider` as it found it.
    fn plan_part(
        &self,
        collider: &mut CellCollider,
        k: usize,
        i: usize,
        ins: Insertion,
        prev: (&Pose, &[f64; 6]),
    ) -> Result<(PartSteps, [f64; 6]), StageFail> {
        let q_prev = prev.1;
        let cell = self.req.cell;
        let m = &cell.motion;
        let max_open = cell.gripper.max_opening_mm;
        let part = &self.req.result.parts[i];
        let ty = self.types[i];
        let d = ins.direction.into_inner();
        let mut worst: Option<StageFail> = None;
        let sf = |rank: u8, step: &'static str, why: Why| StageFail { rank, step, why };

        // The part may also land at any pose its symmetries make the same: a slat held by
        // its top face at the feeder can go against a cube with that face outward, though
        // the result names the face on the cube's side. The grasp's own symmetric turns
        // (in `grasps`) move both ends together and cannot reach that.
        let targets = ty.symmetry_turns().into_iter().map(|turn| {
            part.world_from_part * Pose::from_parts(nalgebra::Translation3::identity(), turn)
        });
        for (world_from_part, feeder) in targets.flat_map(|t| {
            cell.feeders
                .iter()
                .filter(|f| f.part_type == part.type_name)
                .map(move |f| (t, f))
        }) {
            for g in self.grasps(ty) {
                let held = HeldPart::new(&part.id, ty, &g.part_from_tcp);
                let pick = feeder.world_from_part * g.part_from_tcp;
                let pick_pre = pick * tz(-m.approach_mm);
                let pick_up = pick * tz(-m.retract_mm);
                let place = world_from_part * g.part_from_tcp;
                let pre = Pose::from_parts((-d * m.approach_mm).into(), Default::default()) * place;
                let up = place * tz(-m.retract_mm);

                // The place first: it is where the assembly constrains most.
                let place_sols = match self.mover.solutions(&place) {
                    Ok(s) => s,
                    Err(r) => {
                        worst = better(worst, sf(5, "place", r.into()));
                        continue;
                    }
                };
                let pick_sols = match self.mover.solutions(&pick) {
                    Ok(s) => s,
                    Err(r) => {
                        worst = better(worst, sf(1, "pick", r.into()));
                        continue;
                    }
                };

                // Cheap refusals first: a grasp whose place or pick pose collides in every
                // configuration is not worth a tracked line or a transit.
                let free = |sols: &[crate::arm::IkSolution]| -> Result<(), Why> {
                    let mut first = None;
                    for s in sols {
                        match collider.check(&s.joints_deg, g.width, Some(&held)) {
                            None => return Ok(()),
                            Some(c) => {
                                first.get_or_insert(c);
                            }
                        }
                    }
                    Err(first.expect("solutions are never empty here").into())
                };
                if let Err(w) = free(&place_sols) {
                    worst = better(worst, sf(6, "place", w));
                    continue;
                }
                if let Err(w) = free(&pick_sols) {
                    worst = better(worst, sf(2, "pick", w));
                    continue;
                }
                let dist = |a: &[f64; 6], b: &[f64; 6]| {
                    (0..6).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
                };
                let mut pick_order: Vec<&[f64; 6]> =
                    pick_sols.iter().map(|s| &s.joints_deg).collect();
                pick_order.sort_by(|a, b| dist(a, q_prev).partial_cmp(&dist(b, q_prev)).unwrap());
                // Each place group is worked out once, when first wanted.
                let mut place_cache: Vec<Option<Option<Triple>>> = vec![None; place_sols.len()];
                let clearance = m.clearance_mm;
                let ends = Ends {
                    pick,
                    pick_pre,
                    pick_up,
                    place,
                    pre,
                    up,
                };
                for q_pick in pick_order {
                    let waiting = PlacedPart::new(
                        &format!("{} in {}", part.id, feeder.name),
                        ty,
                        &feeder.world_from_part,
                    );
                    let pk = match self.pick_group(collider, q_pick, &ends, &g, &held, waiting) {
                        Ok(t) => t,
                        Err(f) => {
                            worst = better(worst, f);
                            continue;
                        }
                    };
                    let route_pick = match self.mover.transit(
                        collider,
                        prev,
                        (&pick_pre, &pk.0),
                        max_open,
                        None,
                        clearance,
                        true,
                    ) {
                        Ok(v) => v,
                        Err(w) => {
                            worst = better(worst, sf(9, "transit to pick", w));
                            continue;
                        }
                    };
                    let mut ranked: Vec<usize> = (0..place_sols.len()).collect();
                    ranked.sort_by(|&a, &b| {
                        dist(&place_sols[a].joints_deg, &pk.2)
                            .partial_cmp(&dist(&place_sols[b].joints_deg, &pk.2))
                            .unwrap()
                    });
                    for j in ranked {
                        let pl = match place_cache[j] {
                            Some(Some(t)) => t,
                            Some(None) => continue,
                            None => {
                                let r = self.place_group(
                                    collider,
                                    &place_sols[j].joints_deg,
                                    &ends,
                                    &g,
                                    &held,
                                    i,
                                );
                                match r {
                                    Ok(t) => {
                                        place_cache[j] = Some(Some(t));
                                        t
                                    }
                                    Err(f) => {
                                        worst = better(worst, f);
                                        place_cache[j] = Some(None);
                                        continue;
                                    }
                                }
                            }
                        };
                        let route_place = match self.mover.transit(
                            collider,
                            (&pick_up, &pk.2),
                            (&pre, &pl.0),
                            g.width,
                            Some(&held),
                            clearance,
                            true,
                        ) {
                            Ok(v) => v,
                            Err(w) => {
                                worst = better(worst, sf(10, "transit to place", w));
                                continue;
                            }
                        };
                        let steps = self.part_steps(
                            k,
                            i,
                            &g,
                            ins,
                            [&route_pick, &route_place],
                            [
                                (pick_pre, pk.0),
                                (pick, pk.1),
                                (pick_up, pk.2),
                                (pre, pl.0),
                                (place, pl.1),
                                (up, pl.2),
                            ],
                        );
                        return Ok((steps, pl.2));
                    }
                }
            }
        }
        Err(worst.unwrap_or(StageFail {
            rank: 0,
            step: "pick",
            why: "no feeder and grasp to try".to_string().into(),
        }))
    }

    /// Pick approach (open, empty) and pick retract (closed, holding) from the pick solution.
    /// `waiting`: the part as it waits in the feeder, in the way of the open fingers on
    /// the approach.
    fn pick_group(
        &self,
        collider: &mut CellCollider,
        q: &[f64; 6],
        e: &Ends,
        g: &Grasp,
        held: &HeldPart,
        waiting: PlacedPart,
    ) -> Result<Triple, StageFail> {
        let sf = |rank: u8, step: &'static str, why: Why| StageFail { rank, step, why };
        let max_open = self.req.cell.gripper.max_opening_mm;
        if let Some(c) = collider.check(q, g.width, Some(held)) {
            return Err(sf(2, "pick", c.into()));
        }
        let waiting_id = waiting.id.clone();
        collider.place(waiting);
        let approach = self
            .mover
            .linear(collider, q, &e.pick, &e.pick_pre, max_open, None);
        collider.remove(&waiting_id);
        let q_pre = approach.map_err(|w| sf(3, "pick approach", w))?;
        let q_up = self
            .mover
            .linear(collider, q, &e.pick, &e.pick_up, g.width, Some(held))
            .map_err(|w| sf(4, "pick retract", w))?;
        Ok((q_pre, *q, q_up))
    }

    /// Insertion (holding) and release and retract (open, the part placed) from the place
    /// solution; leaves `collider` as it found it.
    fn place_group(
        &self,
        collider: &mut CellCollider,
        q: &[f64; 6],
        e: &Ends,
        g: &Grasp,
        held: &HeldPart,
        i: usize,
    ) -> Result<Triple, StageFail> {
        let sf = |rank: u8, step: &'static str, why: Why| StageFail { rank, step, why };
        let max_open = self.req.cell.gripper.max_opening_mm;
        let part = &self.req.result.parts[i];
        if let Some(c) = collider.check(q, g.width, Some(held)) {
            return Err(sf(6, "place", c.into()));
        }
        let q_pre = self
            .mover
            .linear(collider, q, &e.place, &e.pre, g.width, Some(held))
            .map_err(|w| sf(7, "insertion", w))?;
        collider.place(PlacedPart::new(
            &part.id,
            self.types[i],
            &part.world_from_part,
        ));
        let released = collider
            .check(q, max_open, None)
            .map(Why::from)
            .map_or_else(
                || {
                    self.mover
                        .linear(collider, q, &e.place, &e.up, max_open, None)
                },
                Err,
            );
        collider.remove(&part.id);
        let q_up = released.map_err(|w| sf(8, "release and retract", w))?;
        Ok((q_pre, *q, q_up))
    }
}
