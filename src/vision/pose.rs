//! Initial pose of a recognised part from its area of change: which face it rests on, the
//! height of its top surface, and the minimum-area rectangle of the reconstructed top
//! surface. From colour alone the silhouette includes side faces seen in perspective; a few
//! rounds of predicting the silhouette of the part at the estimated pose and moving the
//! estimate by the difference take that bias out. With depth the top face is measured
//! directly, and the heights over the whole change help choose the face it rests on.

use super::depth::{flush_points, misfit, restore_cut, MISFIT_PIXELS};
use super::image::{convex_hull, min_area_rect, pixels_in_convex, Rect};
use crate::camsim::Primitive;
use crate::catalog::{PartType, ShapeKind};
use crate::frames::CameraModel;
use crate::geometry::Pose;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// One way a part type can rest on a horizontal face: the rotation taking one of its axes
/// to world up, and what the footprint looks like then (rest frame = that rotation applied).
#[derive(Debug, Clone)]
pub struct RestPose {
    pub rotation: UnitQuaternion<f64>,
    /// XY extents [x0, x1, y0, y1] of all shapes, rest frame.
    pub footprint: [f64; 4],
    /// XY extents of the shapes that reach the top.
    pub top_face: [f64; 4],
    /// Top and seat heights relative to the part origin, rest frame.
    pub top_z: f64,
    pub seat_z: f64,
}

/// A type's rest poses and, once for all of them, its shapes in the part frame.
#[derive(Debug, Clone)]
pub struct PartShape {
    /// The six axis-up rest poses (+z first, the catalogue's natural one).
    pub rests: Vec<RestPose>,
    /// Outline points of the shapes (box corners, cylinder rims).
    pub points: Vec<Point3<f64>>,
    /// The shapes as ray-castable solids: what a depth camera would see of the part at a
    /// pose.
    pub solids: Vec<Primitive>,
}

impl RestPose {
    pub fn height(&self) -> f64 {
        self.top_z - self.seat_z
    }
}

fn shape_points(ty: &PartType) -> Vec<Vec<Point3<f64>>> {
    ty.shapes
        .iter()
        .map(|s| {
            let local: Vec<Point3<f64>> = match s.kind {
                ShapeKind::Box { size } => (0..8)
                    .map(|i| {
                        Point3::new(
                            if i & 1 == 0 { -0.5 } else { 0.5 } * size.x,
                            if i & 2 == 0 { -0.5 } else { 0.5 } * size.y,
                            if i & 4 == 0 { -0.5 } else { 0.5 } * size.z,
                        )
                    })
                    .collect(),
                ShapeKind::Cylinder { radius, length } => (0..48)
                    .map(|i| {
                        let a = 2.0 * PI * (i % 24) as f64 / 24.0;
                        let z = if i < 24 { -0.5 } else { 0.5 } * length;
                        Point3::new(radius * a.cos(), radius * a.sin(), z)
                    })
                    .collect(),
            };
            local.iter().map(|p| s.part_from_shape * p).collect()
        })
        .collect()
}

fn extents<'a>(pts: impl Iterator<Item = &'a Point3<f64>>) -> [f64; 4] {
    let mut e = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in pts {
        e[0] = e[0].min(p.x);
        e[1] = e[1].max(p.x);
        e[2] = e[2].min(p.y);
        e[3] = e[3].max(p.y);
    }
    e
}

/// A type's six axis-up rest poses and its shapes.
pub fn part_shape(ty: &PartType) -> PartShape {
    let per_shape = shape_points(ty);
    let ups = [
        Vector3::z(),
        -Vector3::z(),
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
    ];
    let rests = ups
        .iter()
        .map(|a| {
            let rotation = UnitQuaternion::rotation_between(a, &Vector3::z())
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
            let rested: Vec<Vec<Point3<f64>>> = per_shape
                .iter()
                .map(|s| s.iter().map(|p| rotation * p).collect())
                .collect();
            let all: Vec<Point3<f64>> = rested.iter().flatten().cloned().collect();
            let top_z = all.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
            let bottom = all.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
            let top_shapes: Vec<Point3<f64>> = rested
                .iter()
                .filter(|s| s.iter().any(|p| p.z > top_z - 0.5))
                .flatten()
                .cloned()
                .collect();
            // The seat: of the faces turned down, the widest (a bolt sits on its head, its
            // shaft in a hole the geometry does not model).
            let seat_z = ty
                .planes
                .iter()
                .filter(|pl| (rotation * pl.normal.into_inner()).z < -0.999)
                .map(|pl| {
                    let spread = pl
                        .samples
                        .iter()
                        .flat_map(|a| pl.samples.iter().map(move |b| (a - b).norm()))
                        .fold(0.0, f64::max);
                    (spread, (rotation * pl.point).z)
                })
                .fold(None, |best: Option<(f64, f64)>, c| match best {
                    Some(b) if b.0 >= c.0 => Some(b),
                    _ => Some(c),
                })
                .map(|(_, z)| z)
                .unwrap_or(bottom);
            RestPose {
                rotation,
                footprint: extents(all.iter()),
                top_face: extents(top_shapes.iter()),
                top_z,
                seat_z,
            }
        })
        .collect();
    PartShape {
        rests,
        points: per_shape.iter().flatten().cloned().collect(),
        solids: Primitive::of_part(ty, &Pose::identity(), 0),
    }
}

fn dims(e: &[f64; 4]) -> (f64, f64, f64) {
    // Long side, short side, and the rest-frame angle of the long side.
    let (wx, wy) = (e[1] - e[0], e[3] - e[2]);
    if wx >= wy {
        (wx, wy, 0.0)
    } else {
        (wy, wx, FRAC_PI_2)
    }
}

fn center(e: &[f64; 4]) -> [f64; 2] {
    [(e[0] + e[1]) / 2.0, (e[2] + e[3]) / 2.0]
}

/// Back-projects image points onto the plane z = h and takes the minimum-area rectangle.
pub fn rect_on_plane(cam: &CameraModel, image_pts: &[[f64; 2]], h: f64) -> Option<Rect> {
    let pts: Vec<[f64; 2]> = image_pts
        .iter()
        .filter_map(|p| cam.intersect_z(p[0], p[1], h).map(|w| [w.x, w.y]))
        .collect();
    min_area_rect(&convex_hull(pts))
}

/// A pose from a rectangle measured on the plane of the part's top.
fn pose_from_rect(rest: &RestPose, extent: &[f64; 4], r: &Rect, h_top: f64) -> Pose {
    let (_, _, phi) = dims(extent);
    let yaw = r.angle - phi;
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let fc = center(extent);
    let off = rz * Vector3::new(fc[0], fc[1], 0.0);
    Pose::from_parts(
        Translation3::new(r.center[0] - off.x, r.center[1] - off.y, h_top - rest.top_z),
        rz * rest.rotation,
    )
}

fn wrap(a: f64, period: f64) -> f64 {
    let x = a.rem_euclid(period);
    if x > period / 2.0 {
        x - period
    } else {
        x
    }
}

/// Extra cost (mm) of resting on another face than the catalogue's natural one, so that
/// an ambiguous outline keeps the natural pose.
const UNNATURAL_REST_MM: f64 = 2.0;

/// The silhouette of the part at `pose` in the image, parts under `h_support` hidden.
fn predicted_silhouette(
    cam: &CameraModel,
    shape: &PartShape,
    pose: &Pose,
    h_support: f64,
) -> Vec<[f64; 2]> {
    shape
        .points
        .iter()
        .filter_map(|p| {
            let mut w = pose * p;
            w.z = w.z.max(h_support);
            cam.project(&w).map(|(u, v)| [u, v])
        })
        .collect()
}

/// Colour only: the part sits on a surface at `h_support` (accumulated heights); `hull` is
/// the convex outline of its area of change in the image.
pub fn estimate_rgb<'a>(
    cam: &CameraModel,
    shape: &'a PartShape,
    hull: &[[f64; 2]],
    supports: &[f64],
) -> Option<(Pose, &'a RestPose, f64, f64)> {
    // Each surface under the outline and each face the part may rest on is a hypothesis;
    // the one whose predicted silhouette, moved onto the observed one, matches its size
    // best wins (the natural face and the usual support by a small preference).
    let mut best: Option<(f64, Pose, &RestPose, f64, f64)> = None;
    for (j, &h_support) in supports.iter().enumerate() {
        for (k, rest) in shape.rests.iter().enumerate() {
            let h_top = h_support + rest.height();
            let Some(r0) = rect_on_plane(cam, hull, h_top) else {
                continue;
            };
            let (pose, rp) = fit_silhouette(cam, shape, rest, &r0, h_support, h_top);
            let Some(rp) = rp else { continue };
            let prefer =
                if k == 0 { 0.0 } else { UNNATURAL_REST_MM } + if j == 0 { 0.0 } else { 0.5 };
            let cost = (rp.long - r0.long).abs() + (rp.short - r0.short).abs() + prefer;
            if best.as_ref().is_none_or(|b| cost < b.0 - 1e-9) {
                best = Some((cost, pose, rest, h_top, h_support));
            }
        }
    }
    best.map(|(_, p, r, h, s)| (p, r, h, s))
}

/// Prediction-correction on the min-area rectangle: the pose whose predicted silhouette's
/// rectangle (on the plane of the top) lies on the observed one; returns it with that
/// predicted rectangle.
fn fit_silhouette(
    cam: &CameraModel,
    shape: &PartShape,
    rest: &RestPose,
    r0: &Rect,
    h_support: f64,
    h_top: f64,
) -> (Pose, Option<Rect>) {
    let (l, s, _) = dims(&rest.footprint);
    let period = if (l - s).abs() < 0.1 * l {
        FRAC_PI_2
    } else {
        PI
    };
    let mut pose = pose_from_rect(rest, &rest.footprint, r0, h_top);
    let mut last = None;
    for _ in 0..6 {
        let pred = predicted_silhouette(cam, shape, &pose, h_support);
        let Some(rp) = rect_on_plane(cam, &pred, h_top) else {
            break;
        };
        last = Some(rp);
        let dc = [r0.center[0] - rp.center[0], r0.center[1] - rp.center[1]];
        let dth = wrap(r0.angle - rp.angle, period);
        if dc[0].hypot(dc[1]) < 0.01 && dth.abs() < 1e-4 {
            break;
        }
        pose = Pose::from_parts(
            Translation3::new(
                pose.translation.x + dc[0],
                pose.translation.y + dc[1],
                pose.translation.z,
            ),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dth) * pose.rotation,
        );
    }
    (pose, last)
}

/// With depth: `top_outline` are image outline points of the pixels on the top face, whose
/// height `h_top` was measured, and `measured` the world heights over the whole area of
/// change (pixel index, z). Each face the part may rest on gives a pose from the top face's
/// rectangle; the one whose top face matches the rectangle's sides and whose surface
/// matches the measured heights best wins, returned with that cost (mm). Sides alone
/// cannot tell a bolt lying with its shaft hidden from one standing: both show a head-sized
/// top, but a lying head is curved.
pub fn estimate_depth<'a>(
    cam: &CameraModel,
    shape: &'a PartShape,
    top_outline: &[[f64; 2]],
    h_top: f64,
    measured: &[(u32, f64)],
) -> Option<(Pose, &'a RestPose, f64)> {
    let r = rect_on_plane(cam, top_outline, h_top)?;
    let flush = flush_points(cam, measured, h_top);
    let sample: Vec<(u32, f64)> = measured
        .iter()
        .step_by(measured.len().div_ceil(MISFIT_PIXELS).max(1))
        .copied()
        .collect();
    let mut best: Option<(f64, Pose, &RestPose)> = None;
    for (k, rest) in shape.rests.iter().enumerate() {
        let (l, s, _) = dims(&rest.top_face);
        let r = restore_cut(&r, l, s, &flush);
        let unnatural = if k == 0 { 0.0 } else { UNNATURAL_REST_MM };
        let sides = (r.long - l).abs() + (r.short - s).abs() + unnatural;
        // A misfit is never negative: sides already worse than the best need no casting.
        if best.as_ref().is_some_and(|b| sides >= b.0 - 1e-9) {
            continue;
        }
        let pose = pose_from_rect(rest, &rest.top_face, &r, h_top);
        // The rectangle leaves the half turn open; either may be the one the heights fit.
        let heights = misfit(cam, &shape.solids, &pose, &sample).min(misfit(
            cam,
            &shape.solids,
            &half_turn(rest, &pose),
            &sample,
        ));
        let cost = sides + heights;
        if best.as_ref().is_none_or(|b| cost < b.0 - 1e-9) {
            best = Some((cost, pose, rest));
        }
    }
    best.map(|(cost, pose, rest)| (pose, rest, cost))
}

fn polygon_centroid(poly: &[[f64; 2]]) -> Option<[f64; 2]> {
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..poly.len() {
        let p = poly[i];
        let q = poly[(i + 1) % poly.len()];
        let c = p[0] * q[1] - q[0] * p[1];
        a += c;
        cx += (p[0] + q[0]) * c;
        cy += (p[1] + q[1]) * c;
    }
    (a.abs() > 1e-9).then(|| [cx / (3.0 * a), cy / (3.0 * a)])
}

/// A rectangle does not say which way along it a part points. Of the estimate and the
/// estimate turned half a turn about the vertical through its top face's centre, keeps the
/// one whose predicted silhouette has its centroid nearer the observed one, `seen` (the
/// centroid of the changed pixels; the same for a part symmetric under that turn). Only
/// the predicted pixels the camera can see count: where `hidden` says a surface already
/// there stands above the part (a screw's shaft inside the bores it passes through), the
/// change could not show it either.
pub fn orient_by_centroid(
    cam: &CameraModel,
    shape: &PartShape,
    rest: &RestPose,
    pose: Pose,
    seen: [f64; 2],
    h_support: f64,
    hidden: &dyn Fn(usize) -> bool,
) -> Pose {
    let turned = half_turn(rest, &pose);
    let miss = |p: &Pose| {
        let pred = convex_hull(predicted_silhouette(cam, shape, p, h_support));
        visible_centroid(&pred, cam.width as usize, cam.height as usize, hidden)
            .or_else(|| polygon_centroid(&pred))
            .map(|c| (c[0] - seen[0]).hypot(c[1] - seen[1]))
            .unwrap_or(f64::INFINITY)
    };
    if miss(&turned) < miss(&pose) - 0.3 {
        turned
    } else {
        pose
    }
}

/// `pose` turned half a turn about the vertical through its top face's centre.
fn half_turn(rest: &RestPose, pose: &Pose) -> Pose {
    let fc = center(&rest.top_face);
    // The top face's centre in world: the rest frame is the part frame turned by
    // `rest.rotation`, then yawed, so part-frame offsets come back through its inverse.
    let yawed = pose.rotation * rest.rotation.inverse();
    let pivot = pose.translation.vector + yawed * Vector3::new(fc[0], fc[1], 0.0);
    let half = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    let turned_t = pivot + half * (pose.translation.vector - pivot);
    Pose::from_parts(Translation3::from(turned_t), half * pose.rotation)
}

/// The pixels inside the convex polygon `poly` that `hidden` does not hide.
fn visible_pixels(
    poly: &[[f64; 2]],
    width: usize,
    height: usize,
    hidden: &dyn Fn(usize) -> bool,
) -> Vec<u32> {
    let mut px = pixels_in_convex(poly, width, height);
    px.retain(|&i| !hidden(i as usize));
    px
}

/// The centroid of `visible_pixels`; None when none is left.
fn visible_centroid(
    poly: &[[f64; 2]],
    width: usize,
    height: usize,
    hidden: &dyn Fn(usize) -> bool,
) -> Option<[f64; 2]> {
    let px = visible_pixels(poly, width, height, hidden);
    let (su, sv) = px.iter().fold((0.0, 0.0), |(su, sv), &i| {
        (
            su + (i as usize % width) as f64,
            sv + (i as usize / width) as f64,
        )
    });
    let n = px.len() as f64;
    (!px.is_empty()).then(|| [su / n, sv / n])
}
