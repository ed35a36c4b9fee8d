//! Seeded random assemblies of kit-1 parts on the base plate, for benchmarks with many parts
//! (n = 20, 50, 100): grid-aligned cubes and slats stacked on the plate's holes and on each
//! other, screws (some with a washer) bolting slats onto the cubes under them, and cubes
//! resting freely at random positions and yaws, some stacked on each other.
//!
//! Placement is trial and error: a candidate is added, checked against every part already
//! there for interpenetration, and taken back if it collides or leaves the plate's
//! footprint. The plate is 300 × 300 mm, so a hundred parts rise into several layers.

use super::kit1::{put_on, with_plate, CUBE, DISK, PITCH, PLATE, SCREW, STICK3, STICK5};
use super::{find_axis, find_plane, yaw, Anchor, Builder, Seat, TaskError};
use crate::catalog::{Catalog, ShapeKind};
use crate::geometry::collision::{part_obbs, penetration, Obb};
use crate::geometry::{relation_residual, FeaturePair, RelationKind};
use crate::scene::Scene;
use nalgebra::Point3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Depth above which two shapes count as interpenetrating while generating; faces in contact
/// come out at rounding level.
const CONTACT_TOL: f64 = 1e-6;
/// Residual under which a designed relation holds (they hold to rounding).
const HOLDS: f64 = 1e-9;

/// A place where a grid-aligned part can go: the point where a vertical hole axis meets the
/// upward `top` face of `support`.
#[derive(Debug, Clone, Copy)]
struct Slot {
    support: usize,
    at: Point3<f64>,
    /// A slat's hole lying over a cube's vertical hole, the slat resting on that cube: a
    /// screw can go in here.
    boltable: bool,
}

/// A random assembly of `n` movable kit-1 parts on the fixed base plate; the same `seed`
/// gives the same scene.
pub fn random_assembly(catalog: &Catalog, n: usize, seed: u64) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let mut gen = Generator::new(&b, seed)?;
    let plate_type = b.part_type(PLATE)?;
    for i in -4..=4 {
        for j in -4..=4 {
            let at = super::kit1::grid(&b, plate, i, j)?;
            gen.slots.push(Slot {
                support: plate,
                at,
                boltable: false,
            });
        }
    }
    let footprint = plate_type
        .shapes
        .iter()
        .map(|s| match &s.kind {
            ShapeKind::Box { size } => size.x.min(size.y) / 2.0,
            ShapeKind::Cylinder { radius, .. } => *radius,
        })
        .fold(f64::INFINITY, f64::min);

    let limit = 2000 + 400 * n;
    let mut attempts = 0;
    while b.parts.len() - 1 < n {
        attempts += 1;
        if attempts > limit {
            return Err(TaskError::Crowded {
                requested: n,
                placed: b.parts.len() - 1,
                attempts: limit,
            });
        }
        let start = b.parts.len();
        let left = n - (start - 1);
        if !gen.propose(&mut b, plate, left)? {
            continue;
        }
        if gen.collides(&b, start) || !within(&b, start, footprint) {
            while b.parts.len() > start {
                b.pop();
            }
            continue;
        }
        gen.accept(&b, start)?;
    }
    Ok(b.finish())
}

struct Generator {
    rng: ChaCha8Rng,
    slots: Vec<Slot>,
    /// Free cubes with nothing on them yet, onto which another free cube may go.
    free_tops: Vec<usize>,
    /// The free cube the pending trial placement stands on, if any.
    stacked_on: Option<usize>,
    cube: usize,
    stick3: usize,
    stick5: usize,
    screw: usize,
    /// Index of the screw's shaft among its shapes: the thinnest cylinder. The shaft may
    /// pass through any part with a hole on its axis; the head may not.
    shaft: usize,
}

impl Generator {
    fn new(b: &Builder, seed: u64) -> Result<Self, TaskError> {
        let screw = b.part_type(SCREW)?;
        let shaft = screw
            .shapes
            .iter()
            .enumerate()
            .filter_map(|(i, s)| match s.kind {
                ShapeKind::Cylinder { radius, .. } => Some((i, radius)),
                ShapeKind::Box { .. } => None,
            })
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(i, _)| i)
            .ok_or_else(|| TaskError::Geometry("the screw has no cylindrical shaft".into()))?;
        // Names the generator uses, checked once up front.
        for (ty, planes, axes) in [
            (CUBE, &["top", "bottom"][..], &["hole_z"][..]),
            (
                STICK3,
                &["top", "bottom"][..],
                &["hole_1", "hole_2", "hole_3"][..],
            ),
            (
                STICK5,
                &["top", "bottom"][..],
                &["hole_1", "hole_3", "hole_5"][..],
            ),
            (DISK, &["top", "bottom"][..], &["bore"][..]),
            (SCREW, &["head_under"][..], &["shaft"][..]),
        ] {
            let t = b.part_type(ty)?;
            for p in planes {
                find_plane(t, p)?;
            }
            for a in axes {
                find_axis(t, a)?;
            }
        }
        Ok(Generator {
            rng: ChaCha8Rng::seed_from_u64(seed),
            slots: Vec::new(),
            free_tops: Vec::new(),
            stacked_on: None,
            cube: b.type_index(CUBE)?,
            stick3: b.type_index(STICK3)?,
            stick5: b.type_index(STICK5)?,
            screw: b.type_index(SCREW)?,
            shaft,
        })
    }

    fn quarter_turn(&mut self) -> f64 {
        90.0 * self.rng.random_range(0..4) as f64
    }

    /// Adds one trial placement (one to two parts) to the builder; false when the chosen kind
    /// of placement has nowhere to go.
    fn propose(&mut self, b: &mut Builder, plate: usize, left: usize) -> Result<bool, TaskError> {
        self.stacked_on = None;
        let roll = self.rng.random_range(0..100);
        if roll < 28 {
            let Some(slot) = self.pick_slot(|_| true) else {
                return Ok(false);
            };
            let rot = yaw(self.quarter_turn());
            put_on(b, CUBE, rot, slot.support, Anchor::Axis("hole_z"), slot.at)?;
        } else if roll < 43 {
            let Some(slot) = self.pick_slot(|_| true) else {
                return Ok(false);
            };
            self.put_stick(b, slot)?;
        } else if roll < 60 {
            // A slat bolted onto a cube through its middle hole, as one placement, so that
            // bolted joints do not wait for a slat to land on a cube by chance.
            let cube = self.cube;
            let Some(slot) = self.pick_slot(|s| b.parts[s.support].type_index == cube) else {
                return Ok(false);
            };
            if left < 2 {
                return Ok(false);
            }
            let stick = self.put_stick(b, slot)?;
            let at = b.axis_point(stick, self.middle_hole(b, stick))?;
            self.put_screw(b, stick, at, left - 1)?;
        } else if roll < 72 {
            let Some(slot) = self.pick_slot(|s| s.boltable) else {
                return Ok(false);
            };
            self.put_screw(b, slot.support, slot.at, left)?;
        } else if roll < 88 || self.free_tops.is_empty() {
            let x = self.rng.random_range(-125.0..125.0);
            let y = self.rng.random_range(-125.0..125.0);
            let deg = self.rng.random_range(0.0..90.0);
            put_on(
                b,
                CUBE,
                yaw(deg),
                plate,
                Anchor::Origin,
                Point3::new(x, y, 0.0),
            )?;
        } else {
            let below = self.free_tops[self.rng.random_range(0..self.free_tops.len())];
            let dx = self.rng.random_range(-4.0..4.0);
            let dy = self.rng.random_range(-4.0..4.0);
            let deg = self.rng.random_range(-20.0..20.0);
            let world_from_below = b.pose(below);
            let at = world_from_below * Point3::new(dx, dy, 0.0);
            put_on(
                b,
                CUBE,
                world_from_below.rotation * yaw(deg),
                below,
                Anchor::Origin,
                at,
            )?;
            self.stacked_on = Some(below);
        }
        Ok(true)
    }

    fn pick_slot(&mut self, keep: impl Fn(&Slot) -> bool) -> Option<Slot> {
        let choices: Vec<usize> = (0..self.slots.len())
            .filter(|&i| keep(&self.slots[i]))
            .collect();
        if choices.is_empty() {
            return None;
        }
        Some(self.slots[choices[self.rng.random_range(0..choices.len())]])
    }

    /// A slat of random length and quarter-turn yaw, centred on `slot`.
    fn put_stick(&mut self, b: &mut Builder, slot: Slot) -> Result<usize, TaskError> {
        let (ty, middle) = if self.rng.random_bool(0.6) {
            (STICK3, "hole_2")
        } else {
            (STICK5, "hole_3")
        };
        let rot = yaw(self.quarter_turn());
        put_on(b, ty, rot, slot.support, Anchor::Axis(middle), slot.at)
    }

    fn middle_hole(&self, b: &Builder, stick: usize) -> &'static str {
        if b.parts[stick].type_index == self.stick3 {
            "hole_2"
        } else {
            "hole_3"
        }
    }

    /// A screw into the hole of `part` through `at`, sometimes over a washer when there is
    /// room for two more parts.
    fn put_screw(
        &mut self,
        b: &mut Builder,
        part: usize,
        at: Point3<f64>,
        left: usize,
    ) -> Result<(), TaskError> {
        let rot = b.pose(part).rotation;
        let mut under = part;
        if left >= 2 && self.rng.random_bool(0.4) {
            under = put_on(b, DISK, rot, part, Anchor::Axis("bore"), at)?;
        }
        let seat = Seat {
            face: "head_under",
            support: under,
            support_face: "top",
            anchor: Anchor::Axis("shaft"),
            at,
        };
        b.seat(SCREW, rot, seat)?;
        Ok(())
    }

    /// Whether any part from `start` on interpenetrates an earlier part.
    fn collides(&self, b: &Builder, start: usize) -> bool {
        (start..b.parts.len()).any(|k| (0..k).any(|j| self.pair_collides(b, j, k)))
    }

    fn pair_collides(&self, b: &Builder, j: usize, k: usize) -> bool {
        let (bj, bk) = (self.boxes(b, j), self.boxes(b, k));
        for (sj, oj) in bj.iter().enumerate() {
            for (sk, ok) in bk.iter().enumerate() {
                if penetration(oj, ok) <= CONTACT_TOL {
                    continue;
                }
                let through = (self.is_shaft(b, j, sj) && has_hole_on_shaft(b, k, j))
                    || (self.is_shaft(b, k, sk) && has_hole_on_shaft(b, j, k));
                if !through {
                    return true;
                }
            }
        }
        false
    }

    fn is_shaft(&self, b: &Builder, part: usize, shape: usize) -> bool {
        b.parts[part].type_index == self.screw && shape == self.shaft
    }

    fn boxes(&self, b: &Builder, part: usize) -> Vec<Obb> {
        part_obbs(&b.pose(part), b.type_of(part))
    }

    /// Records the accepted parts from `start` on: slots they cover go, slots they offer come.
    fn accept(&mut self, b: &Builder, start: usize) -> Result<(), TaskError> {
        let mut fresh = Vec::new();
        for k in start..b.parts.len() {
            let ti = b.parts[k].type_index;
            if ti == self.cube {
                let at = b.axis_point(k, "hole_z")?;
                if on_grid(&at) {
                    fresh.push(Slot {
                        support: k,
                        at,
                        boltable: false,
                    });
                } else {
                    if let Some(f) = self.stacked_on.take() {
                        self.free_tops.retain(|&t| t != f);
                    }
                    self.free_tops.push(k);
                }
            } else if ti == self.stick3 || ti == self.stick5 {
                let holes = b
                    .type_of(k)
                    .axes
                    .iter()
                    .map(|a| a.name.clone())
                    .collect::<Vec<_>>();
                for hole in holes {
                    let at = b.axis_point(k, &hole)?;
                    let boltable = (0..k).any(|c| {
                        b.parts[c].type_index == self.cube
                            && colinear(b, c, "hole_z", k, &hole)
                            && coplanar(b, c, "top", k, "bottom")
                    });
                    fresh.push(Slot {
                        support: k,
                        at,
                        boltable,
                    });
                }
            }
        }
        let all = b.parts.len();
        let new_parts: Vec<usize> = (start..all).collect();
        let old_parts: Vec<usize> = (0..all).collect();
        let mut kept = Vec::new();
        for s in std::mem::take(&mut self.slots) {
            if !self.slot_blocked(b, &s, &new_parts)? {
                kept.push(s);
            }
        }
        for s in fresh {
            if !self.slot_blocked(b, &s, &old_parts)? {
                kept.push(s);
            }
        }
        self.slots = kept;
        Ok(())
    }

    /// A slot is taken once a cube seated on it would run into one of `parts`.
    fn slot_blocked(&self, b: &Builder, slot: &Slot, parts: &[usize]) -> Result<bool, TaskError> {
        let seat = Seat {
            face: "bottom",
            support: slot.support,
            support_face: "top",
            anchor: Anchor::Axis("hole_z"),
            at: slot.at,
        };
        let probe_pose = b.seat_pose(CUBE, b.pose(slot.support).rotation, seat)?;
        let probe = part_obbs(&probe_pose, &b.catalog.types[self.cube]);
        Ok(parts.iter().any(|&p| {
            self.boxes(b, p)
                .iter()
                .any(|o| probe.iter().any(|q| penetration(o, q) > CONTACT_TOL))
        }))
    }
}

/// Whether every shape of the parts from `start` on stays over the plate (|x|, |y| ≤ half).
fn within(b: &Builder, start: usize, half: f64) -> bool {
    (start..b.parts.len()).all(|k| {
        part_obbs(&b.pose(k), b.type_of(k)).iter().all(|o| {
            (0..2).all(|c| {
                let reach: f64 = (0..3).map(|i| o.half[i] * o.axes[(c, i)].abs()).sum();
                o.center[c].abs() + reach <= half + CONTACT_TOL
            })
        })
    })
}

/// Whether a point lies on the 30 mm hole grid (to rounding).
fn on_grid(p: &Point3<f64>) -> bool {
    [p.x, p.y]
        .iter()
        .all(|v| ((v / PITCH).round() * PITCH - v).abs() < 1e-6)
}

/// Whether part `other` has an axis on the line of the screw `screw`'s shaft.
fn has_hole_on_shaft(b: &Builder, other: usize, screw: usize) -> bool {
    let (ts, to) = (b.type_of(screw), b.type_of(other));
    let Ok(shaft) = find_axis(ts, "shaft") else {
        return false;
    };
    let fs = ts
        .axes
        .iter()
        .position(|a| a.name == shaft.name)
        .unwrap_or(0);
    (0..to.axes.len()).any(|fo| {
        let pair = FeaturePair {
            kind: RelationKind::Colinear,
            fa: fs,
            fb: fo,
        };
        relation_residual(pair, ts, &b.pose(screw), to, &b.pose(other)) < HOLDS
    })
}

fn feature_holds(b: &Builder, kind: RelationKind, a: usize, fa: &str, c: usize, fc: &str) -> bool {
    let (ta, tc) = (b.type_of(a), b.type_of(c));
    let index = |t: &crate::catalog::PartType, name: &str| match kind {
        RelationKind::Coplanar => t.planes.iter().position(|p| p.name == name),
        RelationKind::Colinear => t.axes.iter().position(|x| x.name == name),
    };
    let (Some(ia), Some(ic)) = (index(ta, fa), index(tc, fc)) else {
        return false;
    };
    let pair = FeaturePair {
        kind,
        fa: ia,
        fb: ic,
    };
    relation_residual(pair, ta, &b.pose(a), tc, &b.pose(c)) < HOLDS
}

fn coplanar(b: &Builder, a: usize, fa: &str, c: usize, fc: &str) -> bool {
    feature_holds(b, RelationKind::Coplanar, a, fa, c, fc)
}

fn colinear(b: &Builder, a: usize, fa: &str, c: usize, fc: &str) -> bool {
    feature_holds(b, RelationKind::Colinear, a, fa, c, fc)
}
