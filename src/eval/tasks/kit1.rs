//! The eight simulated tasks of the paper's Fig. 6 (2 to 9 movable parts), composed from
//! kit 1 (`config/parts.toml`) in the spirit of the paper, whose figures are lost (ERRATA):
//! stacks of cubes, slats bolted onto cubes, washers under screw heads, bridges, and parts
//! resting freely so that some of their degrees of freedom are fixed by no relation.
//!
//! The base plate is fixed at the world origin (top face at z = 0, holes on a 30 mm grid).

use super::{basis, build_all, yaw, Anchor, BuildFn, Builder, Seat, Task, TaskError};
use crate::catalog::Catalog;
use crate::geometry::Pose;
use crate::scene::Scene;
use nalgebra::{Point3, UnitQuaternion, Vector3};

pub(crate) const PLATE: &str = "baseplate";
pub(crate) const CUBE: &str = "cube";
pub(crate) const STICK3: &str = "stick3";
pub(crate) const STICK5: &str = "stick5";
pub(crate) const DISK: &str = "disk";
pub(crate) const SCREW: &str = "screw";
pub(crate) const PITCH: f64 = 30.0;
/// The plate's holes run over x, y ∈ {−120, …, 120}.
const GRID_HALF: i64 = 4;

/// A builder with the fixed base plate already in it, as part 0.
pub(crate) fn with_plate(catalog: &Catalog) -> Result<(Builder<'_>, usize), TaskError> {
    let mut b = Builder::new(catalog);
    let plate = b.add_fixed("plate", PLATE, Pose::identity())?;
    Ok((b, plate))
}

/// Name of the plate hole at grid column `i`, row `j` (each in −4..=4, times 30 mm).
pub(crate) fn plate_hole(i: i64, j: i64) -> Result<String, TaskError> {
    if i.abs() > GRID_HALF || j.abs() > GRID_HALF {
        return Err(TaskError::Geometry(format!(
            "grid position ({i}, {j}) is off the base plate"
        )));
    }
    Ok(format!(
        "hole_r{}_c{}",
        j + GRID_HALF + 1,
        i + GRID_HALF + 1
    ))
}

/// World point of the plate hole at grid (i, j).
pub(crate) fn grid(b: &Builder, plate: usize, i: i64, j: i64) -> Result<Point3<f64>, TaskError> {
    b.axis_point(plate, &plate_hole(i, j)?)
}

/// Seats `ty` with its `bottom` on the `top` of `support`, its axis `anchor` over `at`.
pub(crate) fn put_on(
    b: &mut Builder,
    ty: &str,
    rot: UnitQuaternion<f64>,
    support: usize,
    anchor: Anchor,
    at: Point3<f64>,
) -> Result<usize, TaskError> {
    let seat = Seat {
        face: "bottom",
        support,
        support_face: "top",
        anchor,
        at,
    };
    b.seat(ty, rot, seat)
}

/// A part seated on `support` with its axis `axis` on `support`'s axis `over`, its
/// rotation the support's turned by `deg` about the support's own z.
pub(crate) fn stack(
    b: &mut Builder,
    ty: &str,
    axis: &str,
    support: usize,
    over: &str,
    deg: f64,
) -> Result<usize, TaskError> {
    let at = b.axis_point(support, over)?;
    let rot = b.pose(support).rotation * yaw(deg);
    put_on(b, ty, rot, support, Anchor::Axis(axis), at)
}

/// A cube on the plate over the hole at grid (i, j).
pub(crate) fn cube_on_grid(
    b: &mut Builder,
    plate: usize,
    i: i64,
    j: i64,
    deg: f64,
) -> Result<usize, TaskError> {
    let at = grid(b, plate, i, j)?;
    put_on(b, CUBE, yaw(deg), plate, Anchor::Axis("hole_z"), at)
}

/// A cube resting on the plate at (x, y) mm, anywhere; only the contact holds it.
fn cube_free(b: &mut Builder, plate: usize, x: f64, y: f64, deg: f64) -> Result<usize, TaskError> {
    put_on(
        b,
        CUBE,
        yaw(deg),
        plate,
        Anchor::Origin,
        Point3::new(x, y, 0.0),
    )
}

/// A washer on the `top` of `part`, centred on its axis `hole`.
pub(crate) fn washer(b: &mut Builder, part: usize, hole: &str) -> Result<usize, TaskError> {
    stack(b, DISK, "bore", part, hole, 0.0)
}

/// A screw through axis `hole` of `part` (a slat or a washer), its head seated on the part's
/// `top`. Its shaft runs on into whatever lies under the part along that axis.
pub(crate) fn bolt(b: &mut Builder, part: usize, hole: &str) -> Result<usize, TaskError> {
    let at = b.axis_point(part, hole)?;
    let seat = Seat {
        face: "head_under",
        support: part,
        support_face: "top",
        anchor: Anchor::Axis("shaft"),
        at,
    };
    b.seat(SCREW, b.pose(part).rotation, seat)
}

/// The eight tasks, in size order (2..=9 movable parts).
pub fn paper_tasks(catalog: &Catalog) -> Result<Vec<Task>, TaskError> {
    let builders: [(&str, BuildFn); 8] = [
        ("t2_cube_tower", t2_cube_tower),
        ("t3_bolted_stick", t3_bolted_stick),
        ("t4_bridge", t4_bridge),
        ("t5_washer_trap", t5_washer_trap),
        ("t6_side_bolt", t6_side_bolt),
        ("t7_real_task", t7_real_task),
        ("t8_double_deck", t8_double_deck),
        ("t9_workshop", t9_workshop),
    ];
    build_all(catalog, &builders)
}

/// Two cubes stacked over a plate hole, the upper one a quarter turn round, so that its
/// flush side faces carry different names from the lower one's.
fn t2_cube_tower(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let c1 = cube_on_grid(&mut b, plate, -1, 1, 0.0)?;
    stack(&mut b, CUBE, "hole_z", c1, "hole_z", 90.0)?;
    Ok(b.finish())
}

/// A slat across a cube, bolted through its middle hole. The screw's tip reaches 2 mm into
/// the plate hole under the cube.
fn t3_bolted_stick(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let c = cube_on_grid(&mut b, plate, 0, 0, 0.0)?;
    let s = stack(&mut b, STICK3, "hole_2", c, "hole_z", 90.0)?;
    bolt(&mut b, s, "hole_2")?;
    Ok(b.finish())
}

/// A bridge: a slat over two cubes 60 mm apart (its ends flush with their outer faces),
/// bolted to one of them only.
fn t4_bridge(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let a = cube_on_grid(&mut b, plate, -1, -2, 0.0)?;
    cube_on_grid(&mut b, plate, 1, -2, 0.0)?;
    let s = stack(&mut b, STICK3, "hole_1", a, "hole_z", 0.0)?;
    bolt(&mut b, s, "hole_3")?;
    Ok(b.finish())
}

/// The greedy trap (this is the task with the trap; the 4-part bridge has none): two 4 mm
/// washers stacked under one screw head on a slat. Under N3–N4 noise (σ_t = 3–4 mm) the
/// upper washer's observed height is as close to the slat top or to the head as to the lower
/// washer's top, so a per-part threshold decision readily takes `disk_2.bottom` on
/// `stick3_1.top` (or `disk_1.top` on the head), which contradicts the true
/// `disk_1.top`–`disk_2.bottom` contact given the washers' thickness.
fn t5_washer_trap(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let c = cube_on_grid(&mut b, plate, 2, 2, 0.0)?;
    let s = stack(&mut b, STICK3, "hole_2", c, "hole_z", 0.0)?;
    let d1 = washer(&mut b, s, "hole_2")?;
    let d2 = washer(&mut b, d1, "bore")?;
    bolt(&mut b, d2, "bore")?;
    Ok(b.finish())
}

/// A slat standing on its end against the side of a two-cube tower, bolted horizontally
/// into the upper cube through a washer; its lower hole lines up with the lower cube's
/// hole. Beside it a cube rests freely on the plate, turned 30°, off the hole grid: its x, y
/// and rotation about z are fixed by no relation.
fn t6_side_bolt(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let c1 = cube_on_grid(&mut b, plate, -2, 0, 0.0)?;
    stack(&mut b, CUBE, "hole_z", c1, "hole_z", 0.0)?;
    // Slat length (part x) up, its bottom face (part −z) against the cubes' +x faces.
    let upright = basis([0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]);
    let at = b.axis_point(c1, "hole_x")?;
    let seat = Seat {
        face: "bottom",
        support: c1,
        support_face: "px",
        anchor: Anchor::Axis("hole_1"),
        at,
    };
    let s = b.seat(STICK3, upright, seat)?;
    let d = washer(&mut b, s, "hole_2")?;
    bolt(&mut b, d, "bore")?;
    cube_free(&mut b, plate, 60.0, -45.0, 30.0)?;
    Ok(b.finish())
}

/// In the spirit of the paper's real seven-block task (Fig. 7–8: CU, ST, DI, SC): a long
/// slat bridging two cubes, bolted to both (one screw with a washer), and a third cube
/// sitting on the slat's overhanging end, flush with it.
fn t7_real_task(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let a = cube_on_grid(&mut b, plate, -1, 2, 0.0)?;
    cube_on_grid(&mut b, plate, 1, 2, 0.0)?;
    let s = stack(&mut b, STICK5, "hole_2", a, "hole_z", 0.0)?;
    bolt(&mut b, s, "hole_2")?;
    let d = washer(&mut b, s, "hole_4")?;
    bolt(&mut b, d, "bore")?;
    stack(&mut b, CUBE, "hole_z", s, "hole_1", 0.0)?;
    Ok(b.finish())
}

/// Two decks of three touching cubes, each deck capped by a slat through all three hole
/// axes. Like the paper's 8-block task, every degree of freedom of every part is fixed by
/// relations (cube yaw by the shared x holes and touching faces), up to the parts'
/// symmetries.
fn t8_double_deck(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let first = cube_on_grid(&mut b, plate, -1, -3, 0.0)?;
    cube_on_grid(&mut b, plate, 0, -3, 0.0)?;
    cube_on_grid(&mut b, plate, 1, -3, 0.0)?;
    let s1 = stack(&mut b, STICK3, "hole_1", first, "hole_z", 0.0)?;
    let upper = stack(&mut b, CUBE, "hole_z", s1, "hole_1", 0.0)?;
    stack(&mut b, CUBE, "hole_z", s1, "hole_2", 0.0)?;
    stack(&mut b, CUBE, "hole_z", s1, "hole_3", 0.0)?;
    // Turned half round: its hole_3 now lies at the −x end, over the first upper cube.
    stack(&mut b, STICK3, "hole_3", upper, "hole_z", 180.0)?;
    Ok(b.finish())
}

/// A mix: a slat bolted across two cubes along y with a loose washer on its middle hole; a
/// free cube turned 30° with another cube on it, offset and turned 75° (nothing but contact
/// fixes either); and a long slat lying on its side, turned 15°.
fn t9_workshop(catalog: &Catalog) -> Result<Scene, TaskError> {
    let (mut b, plate) = with_plate(catalog)?;
    let a = cube_on_grid(&mut b, plate, -3, -3, 0.0)?;
    cube_on_grid(&mut b, plate, -3, -1, 0.0)?;
    let s = stack(&mut b, STICK3, "hole_1", a, "hole_z", 90.0)?;
    bolt(&mut b, s, "hole_1")?;
    bolt(&mut b, s, "hole_3")?;
    washer(&mut b, s, "hole_2")?;
    let c = cube_free(&mut b, plate, 55.0, 20.0, 30.0)?;
    let at = b.pose(c) * Point3::new(0.0, 0.0, 15.0) + Vector3::new(3.0, -4.0, 0.0);
    put_on(&mut b, CUBE, yaw(75.0), c, Anchor::Origin, at)?;
    // On its side: part −y (side_ny) down, then turned about the vertical.
    let on_side = yaw(15.0) * super::turn(Vector3::x_axis(), 90.0);
    let seat = Seat {
        face: "side_ny",
        support: plate,
        support_face: "top",
        anchor: Anchor::Origin,
        at: Point3::new(0.0, 90.0, 0.0),
    };
    b.seat(STICK5, on_side, seat)?;
    Ok(b.finish())
}
