//! Generality tasks on kit 2 (`tests/data/kit2.toml`), a catalogue that shares no name and
//! no dimension with kit 1: blocks with two bores at 20 mm pitch, slabs, pins with a collar,
//! rings, on a fixed table that is neither at the world origin nor axis-aligned with it, so
//! that nothing in the inference can lean on kit 1 or on a plate at the identity.

use super::{basis, build_all, yaw, Anchor, BuildFn, Builder, Seat, Task, TaskError};
use crate::catalog::Catalog;
use crate::geometry::Pose;
use crate::scene::Scene;
use nalgebra::{Point3, Translation3, UnitQuaternion};

const TABLE: &str = "table";
const BLOCK: &str = "block";
const SLAB: &str = "slab";
const PIN: &str = "pin";
const RING: &str = "ring";
const PITCH: f64 = 20.0;

fn with_table(catalog: &Catalog) -> Result<(Builder<'_>, usize), TaskError> {
    let mut b = Builder::new(catalog);
    let pose = Pose::from_parts(Translation3::new(250.0, -100.0, 720.0), yaw(90.0));
    let table = b.add_fixed("table", TABLE, pose)?;
    Ok((b, table))
}

/// World point of the table socket at table coordinates (x, y) mm.
fn socket(b: &Builder, table: usize, x: f64, y: f64) -> Result<Point3<f64>, TaskError> {
    let col = (x + 60.0) / PITCH + 1.0;
    let row = (y + 20.0) / PITCH;
    if col.fract() != 0.0
        || row.fract() != 0.0
        || !(1.0..=7.0).contains(&col)
        || !(0.0..=2.0).contains(&row)
    {
        return Err(TaskError::Geometry(format!(
            "no table socket at ({x}, {y})"
        )));
    }
    let row = ["a", "b", "c"][row as usize];
    b.axis_point(table, &format!("socket_{row}{}", col as usize))
}

/// Seats `ty` by `face` on `support_face` of `support`, turned by `rot` relative to the
/// support, with its axis `anchor` over `at`.
#[allow(clippy::too_many_arguments)]
fn seat_rel(
    b: &mut Builder,
    ty: &str,
    face: &str,
    support: usize,
    support_face: &str,
    rot: UnitQuaternion<f64>,
    anchor: Anchor,
    at: Point3<f64>,
) -> Result<usize, TaskError> {
    let rot = b.pose(support).rotation * rot;
    let seat = Seat {
        face,
        support,
        support_face,
        anchor,
        at,
    };
    b.seat(ty, rot, seat)
}

/// A block on the table with `bore_a` over the socket at table (x, y).
fn block_on_sockets(b: &mut Builder, table: usize, x: f64, y: f64) -> Result<usize, TaskError> {
    let at = socket(b, table, x, y)?;
    seat_rel(
        b,
        BLOCK,
        "lower",
        table,
        "surface",
        yaw(0.0),
        Anchor::Axis("bore_a"),
        at,
    )
}

/// A pin through axis `hole` of `part`, its collar on the face `face` of the part.
fn pin(b: &mut Builder, part: usize, face: &str, hole: &str) -> Result<usize, TaskError> {
    let at = b.axis_point(part, hole)?;
    seat_rel(
        b,
        PIN,
        "collar",
        part,
        face,
        yaw(0.0),
        Anchor::Axis("pin_axis"),
        at,
    )
}

pub fn kit2_tasks(catalog: &Catalog) -> Result<Vec<Task>, TaskError> {
    let builders: [(&str, BuildFn); 4] = [
        ("k2_pinned_block", k2_pinned_block),
        ("k2_slab_on_block", k2_slab_on_block),
        ("k2_ringed_bridge", k2_ringed_bridge),
        ("k2_mixed", k2_mixed),
    ];
    build_all(catalog, &builders)
}

/// A block over two sockets, pinned through one bore; the pin's tip reaches 4 mm into the
/// socket below.
fn k2_pinned_block(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, table) = with_table(catalog)?;
    let k = block_on_sockets(&mut b, table, -60.0, 0.0)?;
    pin(&mut b, k, "upper", "bore_b")?;
    Ok(b.finish())
}

/// A slab on a block, offset so that its middle and outer holes line up with the block's
/// bores, pinned through into the block.
fn k2_slab_on_block(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, table) = with_table(catalog)?;
    let k = block_on_sockets(&mut b, table, -20.0, -20.0)?;
    let at = b.axis_point(k, "bore_a")?;
    let s = seat_rel(
        &mut b,
        SLAB,
        "face_down",
        k,
        "upper",
        yaw(0.0),
        Anchor::Axis("slot_2"),
        at,
    )?;
    pin(&mut b, s, "face_up", "slot_3")?;
    Ok(b.finish())
}

/// A slab bridging two blocks (outer holes over a bore of each), pinned through a ring into
/// the second block.
fn k2_ringed_bridge(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, table) = with_table(catalog)?;
    let k1 = block_on_sockets(&mut b, table, -40.0, 20.0)?;
    block_on_sockets(&mut b, table, 20.0, 20.0)?;
    let at = b.axis_point(k1, "bore_b")?;
    let s = seat_rel(
        &mut b,
        SLAB,
        "face_down",
        k1,
        "upper",
        yaw(0.0),
        Anchor::Axis("slot_1"),
        at,
    )?;
    let at = b.axis_point(s, "slot_3")?;
    let r = seat_rel(
        &mut b,
        RING,
        "ring_face_b",
        s,
        "face_up",
        yaw(0.0),
        Anchor::Axis("ring_axis"),
        at,
    )?;
    pin(&mut b, r, "ring_face_a", "ring_axis")?;
    Ok(b.finish())
}

/// Two blocks stacked (the upper one half a turn round, its bores over the lower's) and
/// pinned; a
/// slab lying loose on the table at 35° with a ring lying loose on it; a block standing on
/// its end, turned 20°.
fn k2_mixed(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, table) = with_table(catalog)?;
    let k1 = block_on_sockets(&mut b, table, 0.0, 0.0)?;
    let at = b.axis_point(k1, "bore_b")?;
    let k2 = seat_rel(
        &mut b,
        BLOCK,
        "lower",
        k1,
        "upper",
        yaw(180.0),
        Anchor::Axis("bore_a"),
        at,
    )?;
    pin(&mut b, k2, "upper", "bore_a")?;
    let at = b.pose(table) * Point3::new(-120.0, 60.0, 0.0);
    let s = seat_rel(
        &mut b,
        SLAB,
        "face_down",
        table,
        "surface",
        yaw(35.0),
        Anchor::Origin,
        at,
    )?;
    let at = b.pose(s) * Point3::new(10.0, 5.0, 0.0);
    seat_rel(
        &mut b,
        RING,
        "ring_face_b",
        s,
        "face_up",
        yaw(0.0),
        Anchor::Origin,
        at,
    )?;
    // Part x up: the block stands on its −x end face.
    let standing = yaw(20.0) * basis([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]);
    let at = b.pose(table) * Point3::new(100.0, -80.0, 0.0);
    seat_rel(
        &mut b,
        BLOCK,
        "face_w",
        table,
        "surface",
        standing,
        Anchor::Origin,
        at,
    )?;
    Ok(b.finish())
}
