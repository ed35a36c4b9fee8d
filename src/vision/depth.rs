//! What the depth plane says about a change: the world height of each of its pixels, which
//! of them show a surface the scene did not have before, the top face (and where leaving
//! those out cut it short), and how far the heights a part would show at a pose are from
//! the measured ones. The last tells apart rest poses whose top faces look alike (a bolt
//! lying with its shaft hidden in bores, or standing on its head: both show a head-sized
//! top, but a lying head is curved).

use super::image::Rect;
use crate::camsim::Primitive;
use crate::frames::CameraModel;
use crate::geometry::Pose;

/// A surface seen within this (mm) of the height the scene already had at that pixel was
/// there before.
const ALREADY_THERE_MM: f64 = 1.5;

/// Height misfits larger than this (mm) count as this much: a pixel the pose does not
/// explain at all (the part predicted elsewhere, or nothing hit) is one such miss.
const MISFIT_CAP_MM: f64 = 10.0;

/// At most this many measured pixels are compared with a pose's predicted heights.
pub const MISFIT_PIXELS: usize = 400;

/// Points within this (mm) of the top face's height are on the top face.
const TOP_BAND_MM: f64 = 1.5;

/// A top face this much (mm) shorter than the rest's is looked at for a cut, up to this
/// share of the rest's side: a cut takes a strip off a side, not most of the face (a
/// neighbour's top flush beside a small face would otherwise make it any larger rest).
const CUT_MIN_MM: f64 = 1.0;
const CUT_MAX_SHARE: f64 = 0.25;

/// At least this many flush points beyond one side, and four times those beyond the other,
/// make a cut.
const CUT_MIN_POINTS: usize = 8;

/// A settled image noisier than this per pixel (mm) has its depths taken as the median of
/// each pixel's neighbourhood: a mean of one or two frames keeps nearly all of a camera's
/// noise, and the top face's band of heights would then hold only its upper part.
const SMOOTH_ABOVE_MM: f32 = 0.75;

/// The neighbourhood's half width, pixels: the median of 5 × 5 takes a 3 mm noise under
/// 1 mm, and keeps a straight edge in place (a corner rounds off by a pixel or so).
const SMOOTH_RADIUS: usize = 2;

/// Changed pixels under one in this many of their hull's are a broken ring (a part on one
/// of its own colour), not the part's top: with depth, the whole hull is measured. The ring
/// of a 4 mm washer on another fills 1 / 20 of its hull; a part seen whole fills nearly all.
const SPARSE_CHANGE: usize = 4;

/// The world heights of a change (`world_heights`): of its changed pixels, or of their
/// whole hull (`hull`) where they are a broken ring. `noise` is the two settled images'
/// `depth_noise_floor`: above `SMOOTH_ABOVE_MM` of noise a pixel, depths are smoothed.
pub fn measure(
    cam: &CameraModel,
    depth: &[f32],
    changed: &[u32],
    hull: &[u32],
    noise: Option<f32>,
) -> Vec<(u32, f64)> {
    // Two settled images as noisy as each other: the median |a − b| of normal noise is
    // 0.674 √2 σ.
    let sigma = noise.unwrap_or(0.0) / (0.674 * std::f32::consts::SQRT_2);
    // A part stacked on one of its own colour, its rise under the depth threshold, changes
    // only a broken ring: its top is all of the ring's hull.
    let pixels = if changed.len() * SPARSE_CHANGE < hull.len() {
        hull
    } else {
        changed
    };
    world_heights(cam, depth, pixels, sigma > SMOOTH_ABOVE_MM)
}

/// The world height of every pixel of `pixels` that has a depth (pixel index, z); with
/// `smooth`, the depth of each is the median of the readings around it.
fn world_heights(
    cam: &CameraModel,
    depth: &[f32],
    pixels: &[u32],
    smooth: bool,
) -> Vec<(u32, f64)> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut window = Vec::with_capacity((2 * SMOOTH_RADIUS + 1).pow(2));
    pixels
        .iter()
        .filter_map(|&i| {
            let i = i as usize;
            let (u, v) = (i % w, i / w);
            let z = if smooth && depth[i] > 0.0 {
                window.clear();
                let r = SMOOTH_RADIUS;
                for y in v.saturating_sub(r)..(v + r + 1).min(h) {
                    for x in u.saturating_sub(r)..(u + r + 1).min(w) {
                        let d = depth[y * w + x];
                        if d > 0.0 {
                            window.push(d);
                        }
                    }
                }
                let k = window.len() / 2;
                *window.select_nth_unstable_by(k, f32::total_cmp).1
            } else {
                depth[i]
            };
            (z > 0.0).then(|| (i as u32, cam.unproject(u as f64, v as f64, z as f64).z))
        })
        .collect()
}

/// The points whose height differs from the one the scene already had there, `heights`
/// (per pixel). A settled image that caught the hand over the last part can put a strip
/// of its top into this change, flush beside the new top at the same height; but the
/// accumulated heights are only as exact as the earlier changes' outlines, so the caller
/// tries the top face with and without these points.
pub fn not_already_there(pts: &[(u32, f64)], heights: &[f32]) -> Vec<(u32, f64)> {
    pts.iter()
        .filter(|p| (p.1 - heights[p.0 as usize] as f64).abs() >= ALREADY_THERE_MM)
        .copied()
        .collect()
}

/// The pixels on the top face of `pts` (pixel index, world z) and the face's height.
pub fn top_face(pts: &[(u32, f64)]) -> Option<(Vec<u32>, f64)> {
    let mut zs: Vec<f64> = pts.iter().map(|p| p.1).collect();
    zs.sort_by(f64::total_cmp);
    let high = *zs.get((zs.len() * 97 / 100).min(zs.len().saturating_sub(1)))?;
    let top: Vec<f64> = zs.into_iter().filter(|z| *z > high - 2.5).collect();
    let h_top = top[top.len() / 2];
    let px: Vec<u32> = pts
        .iter()
        .filter(|p| (p.1 - h_top).abs() < TOP_BAND_MM)
        .map(|p| p.0)
        .collect();
    (px.len() >= 8).then_some((px, h_top))
}

/// The points of `measured` on the top face's plane `h_top` (the plane the rectangle of
/// the top is measured on), whether or not they were kept in the top face.
pub fn flush_points(cam: &CameraModel, measured: &[(u32, f64)], h_top: f64) -> Vec<[f64; 2]> {
    let w = cam.width as usize;
    measured
        .iter()
        .filter(|p| (p.1 - h_top).abs() < TOP_BAND_MM)
        .filter_map(|&(i, _)| {
            let i = i as usize;
            cam.intersect_z((i % w) as f64, (i / w) as f64, h_top)
                .map(|q| [q.x, q.y])
        })
        .collect()
}

/// The top face's rectangle `r` with each side the rest's top face (`long`, `short`, mm)
/// is missing restored where the top face was cut: where the points left out as already
/// there continue it flush on one side only (the accumulated heights of an earlier part
/// whose outline reached over this one's place), the rectangle grows on that side by what
/// it lacks. A face cut on both sides, or short with nothing flush beside it, is left as
/// measured. `flush` are [`flush_points`]; those of the top face itself lie inside `r`.
pub fn restore_cut(r: &Rect, long: f64, short: f64, flush: &[[f64; 2]]) -> Rect {
    let mut out = *r;
    let (c, s) = (r.angle.cos(), r.angle.sin());
    // Along the long side, then across it: (direction, wanted width, measured, the other).
    let axes = [
        ([c, s], long, r.long, r.short),
        ([-s, c], short, r.short, r.long),
    ];
    for (k, (dir, want, have, other)) in axes.into_iter().enumerate() {
        let lack = want - have;
        if lack < CUT_MIN_MM || lack > CUT_MAX_SHARE * want {
            continue;
        }
        let (mut plus, mut minus) = (0usize, 0usize);
        for p in flush {
            let d = [p[0] - r.center[0], p[1] - r.center[1]];
            let along = d[0] * dir[0] + d[1] * dir[1];
            let across = -d[0] * dir[1] + d[1] * dir[0];
            if across.abs() > other / 2.0 || along.abs() <= have / 2.0 {
                continue;
            }
            if along.abs() <= have / 2.0 + lack {
                *if along > 0.0 { &mut plus } else { &mut minus } += 1;
            }
        }
        let side = if plus >= CUT_MIN_POINTS && plus >= 4 * minus {
            1.0
        } else if minus >= CUT_MIN_POINTS && minus >= 4 * plus {
            -1.0
        } else {
            continue;
        };
        out.center[0] += side * dir[0] * lack / 2.0;
        out.center[1] += side * dir[1] * lack / 2.0;
        if k == 0 {
            out.long = want;
        } else {
            out.short = want;
        }
    }
    out
}

/// Mean misfit (mm, each capped) between the measured world heights `measured` (pixel
/// index, z) and the heights the surface of `solids` (part frame) would have there with the
/// part at `world_from_part`.
pub fn misfit(
    cam: &CameraModel,
    solids: &[Primitive],
    world_from_part: &Pose,
    measured: &[(u32, f64)],
) -> f64 {
    if measured.is_empty() {
        return 0.0;
    }
    let placed: Vec<Primitive> = solids
        .iter()
        .map(|s| Primitive {
            world_from_solid: world_from_part * s.world_from_solid,
            ..s.clone()
        })
        .collect();
    let o = cam.camera_center();
    let w = cam.width as usize;
    let rot = cam.world_from_camera.rotation;
    let total: f64 = measured
        .iter()
        .map(|&(i, z)| {
            let i = i as usize;
            let d = rot * cam.ray_camera((i % w) as f64, (i / w) as f64);
            placed
                .iter()
                .filter_map(|s| s.hit(&o, &d).map(|h| h.0))
                .min_by(f64::total_cmp)
                .map_or(MISFIT_CAP_MM, |t| {
                    (o.z + t * d.z - z).abs().min(MISFIT_CAP_MM)
                })
        })
        .sum();
    total / measured.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parse_catalog;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn camera() -> CameraModel {
        CameraModel {
            camera_id: 1,
            width: 640,
            height: 480,
            fx: 900.0,
            fy: 900.0,
            cx: 319.5,
            cy: 239.5,
            world_from_camera: Pose::from_parts(
                Translation3::new(0.0, 0.0, 650.0),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            ),
        }
    }

    /// Heights cast from the part at `truth` fit `truth` exactly, and a pose 5 mm higher by
    /// 5 mm on every pixel the two share.
    #[test]
    fn the_true_pose_explains_its_own_heights() {
        let cat =
            parse_catalog(include_str!("../../config/parts.toml"), "config/parts.toml").unwrap();
        let cube = cat.types.iter().find(|t| t.name == "cube").unwrap();
        let solids = Primitive::of_part(cube, &Pose::identity(), 0);
        let cam = camera();
        let truth = Pose::from_parts(
            Translation3::new(20.0, -10.0, 15.0),
            UnitQuaternion::identity(),
        );
        let placed = Primitive::of_part(cube, &truth, 0);
        let o = cam.camera_center();
        let rot = cam.world_from_camera.rotation;
        let measured: Vec<(u32, f64)> = (0..640u32 * 480)
            .step_by(7)
            .filter_map(|i| {
                let d = rot * cam.ray_camera((i % 640) as f64, (i / 640) as f64);
                placed
                    .iter()
                    .filter_map(|s| s.hit(&o, &d).map(|h| h.0))
                    .min_by(f64::total_cmp)
                    .map(|t| (i, o.z + t * d.z))
            })
            .collect();
        assert!(measured.len() > 100);
        assert!(misfit(&cam, &solids, &truth, &measured) < 1e-9);
        let higher = Pose::from_parts(
            Translation3::new(20.0, -10.0, 20.0),
            UnitQuaternion::identity(),
        );
        let m = misfit(&cam, &solids, &higher, &measured);
        assert!(m > 4.0 && m <= 10.0, "{m}");
        let (px, h_top) = top_face(&measured).unwrap();
        assert!((h_top - 30.0).abs() < 1e-9 && px.len() * 2 > measured.len());
    }

    /// A 30 × 30 top measured 24 mm across, with points flush beside the short side on
    /// one side only, is restored there; flush on both sides, or none, it stays measured.
    #[test]
    fn a_top_cut_on_one_side_is_restored_on_that_side() {
        let angle = 0.3f64;
        let (c, s) = (angle.cos(), angle.sin());
        let r = Rect {
            center: [10.0, -5.0],
            angle,
            long: 30.0,
            short: 24.0,
        };
        // A grid of points (rect frame), mapped to world.
        let band = |lo: f64, hi: f64| -> Vec<[f64; 2]> {
            let mut v = Vec::new();
            for i in 0..20 {
                for j in 0..4 {
                    let (a, b) = (
                        -14.0 + 1.5 * i as f64,
                        lo + (hi - lo) * (j as f64 + 0.5) / 4.0,
                    );
                    v.push([r.center[0] + a * c - b * s, r.center[1] + a * s + b * c]);
                }
            }
            v
        };
        let restored = restore_cut(&r, 30.0, 30.0, &band(12.0, 17.0));
        assert!((restored.short - 30.0).abs() < 1e-12 && restored.long == 30.0);
        let moved = [
            restored.center[0] - r.center[0],
            restored.center[1] - r.center[1],
        ];
        assert!((moved[0] - (-s * 3.0)).abs() < 1e-12 && (moved[1] - c * 3.0).abs() < 1e-12);

        let mut both = band(12.0, 17.0);
        both.extend(band(-17.0, -12.0));
        assert_eq!(restore_cut(&r, 30.0, 30.0, &both), r);
        assert_eq!(restore_cut(&r, 30.0, 30.0, &[]), r);
        // A rest half again as wide is not made out of a neighbour's flush top.
        assert_eq!(restore_cut(&r, 30.0, 40.0, &band(12.0, 28.0)), r);
    }
}
