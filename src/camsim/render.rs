//! Ray casting of the catalogue's primitives (boxes, cylinders), capsules for the hand and
//! forearm, and the table plane. The static scene is cast once per change into a cached
//! shaded image and depth; each frame re-casts only the screen-space box of what moves.

use crate::catalog::{PartType, ShapeKind};
use crate::frames::CameraModel;
use crate::geometry::Pose;
use nalgebra::{Point3, Vector3};

/// A solid with its world placement, ready for ray tests.
#[derive(Debug, Clone)]
pub struct Primitive {
    pub solid: Solid,
    /// The camera centre and ray rotation expressed in the solid's frame are what the tests
    /// need; the frame itself is kept to rotate normals back.
    pub world_from_solid: Pose,
    pub color: [f32; 3],
    /// Index of the scene part it belongs to (u16::MAX: not a part).
    pub part: u16,
}

#[derive(Debug, Clone, Copy)]
pub enum Solid {
    Box {
        half: Vector3<f64>,
    },
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// Segment from the frame origin along +z of `length`, radius `radius`.
    Capsule {
        radius: f64,
        length: f64,
    },
}

impl Primitive {
    /// Every shape of a part type at `world_from_part`.
    pub fn of_part(ty: &PartType, world_from_part: &Pose, part: u16) -> Vec<Primitive> {
        let color = ty.color.map(|c| c as f32);
        ty.shapes
            .iter()
            .map(|s| Primitive {
                solid: match s.kind {
                    ShapeKind::Box { size } => Solid::Box { half: size / 2.0 },
                    ShapeKind::Cylinder { radius, length } => Solid::Cylinder {
                        radius,
                        half_length: length / 2.0,
                    },
                },
                world_from_solid: world_from_part * s.part_from_shape,
                color,
                part,
            })
            .collect()
    }

    /// Corners of a box bounding the solid, world frame.
    pub(crate) fn bound_corners(&self) -> [Point3<f64>; 8] {
        let (lo, hi) = match self.solid {
            Solid::Box { half } => (-half, half),
            Solid::Cylinder {
                radius,
                half_length,
            } => (
                Vector3::new(-radius, -radius, -half_length),
                Vector3::new(radius, radius, half_length),
            ),
            Solid::Capsule { radius, length } => (
                Vector3::new(-radius, -radius, -radius),
                Vector3::new(radius, radius, length + radius),
            ),
        };
        let mut out = [Point3::origin(); 8];
        for (i, c) in out.iter_mut().enumerate() {
            let p = Vector3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            *c = self.world_from_solid * Point3::from(p);
        }
        out
    }

    /// Ray parameter and world normal of the first hit, the ray being o + s·d (world).
    #[inline]
    pub fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let ol = self.world_from_solid.inverse_transform_point(o).coords;
        let dl = self.world_from_solid.inverse_transform_vector(d);
        let (s, nl) = match self.solid {
            Solid::Box { half } => hit_box(&ol, &dl, &half)?,
            Solid::Cylinder {
                radius,
                half_length,
            } => hit_cylinder(&ol, &dl, radius, half_length)?,
            Solid::Capsule { radius, length } => hit_capsule(&ol, &dl, radius, length)?,
        };
        Some((s, self.world_from_solid.rotation * nl))
    }
}

fn hit_box(o: &Vector3<f64>, d: &Vector3<f64>, half: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    let mut axis = 0;
    let mut sign = 1.0;
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[k];
        let mut a = (-half[k] - o[k]) * inv;
        let mut b = (half[k] - o[k]) * inv;
        let mut s = -1.0;
        if a > b {
            std::mem::swap(&mut a, &mut b);
            s = 1.0;
        }
        if a > t0 {
            t0 = a;
            axis = k;
            sign = s;
        }
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    if t0 <= 0.0 {
        return None;
    }
    let mut n = Vector3::zeros();
    n[axis] = sign;
    Some((t0, n))
}

fn hit_cylinder(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<(f64, Vector3<f64>)> {
    let mut best: Option<(f64, Vector3<f64>)> = None;
    // Side.
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-15 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = (-b - disc.sqrt()) / a;
            if s > 0.0 {
                let z = o.z + s * d.z;
                if z.abs() <= h {
                    let p = o + d * s;
                    best = Some((s, Vector3::new(p.x / r, p.y / r, 0.0)));
                }
            }
        }
    }
    // Caps.
    if d.z.abs() > 1e-15 {
        for (zc, nz) in [(h, 1.0), (-h, -1.0)] {
            let s = (zc - o.z) / d.z;
            if s > 0.0 && best.is_none_or(|(b, _)| s < b) {
                let p = o + d * s;
                if p.x * p.x + p.y * p.y <= r * r {
                    best = Some((s, Vector3::new(0.0, 0.0, nz)));
                }
            }
        }
    }
    best
}

fn hit_capsule(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    r: f64,
    len: f64,
) -> Option<(f64, Vector3<f64>)> {
    // Closest approach of the ray to the segment, then a sphere test at that point: exact
    // enough for an occluder whose outline is all that matters.
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let sphere = |c: Vector3<f64>| -> Option<f64> {
        let oc = o - c;
        let a = d.norm_squared();
        let b = oc.dot(d);
        let cc = oc.norm_squared() - r * r;
        let disc = b * b - a * cc;
        (disc >= 0.0)
            .then(|| (-b - disc.sqrt()) / a)
            .filter(|s| *s > 0.0)
    };
    // Side (infinite cylinder along z), limited to 0..len.
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-15 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = (-b - disc.sqrt()) / a;
            let z = o.z + s * d.z;
            if s > 0.0 && (0.0..=len).contains(&z) {
                let p = o + d * s;
                best = Some((s, Vector3::new(p.x, p.y, 0.0) / r));
            }
        }
    }
    for c in [Vector3::zeros(), Vector3::new(0.0, 0.0, len)] {
        if let Some(s) = sphere(c) {
            if best.is_none_or(|(b, _)| s < b) {
                best = Some((s, ((o + d * s) - c) / r));
            }
        }
    }
    best
}

/// Shading: colour · (ambient + diffuse · max(0, n·l)).
#[derive(Debug, Clone, Copy)]
pub struct Shading {
    pub light: Vector3<f64>,
    pub ambient: f64,
}

impl Shading {
    #[inline]
    pub fn shade(&self, color: [f32; 3], n: &Vector3<f64>) -> [f32; 3] {
        let k = (self.ambient + (1.0 - self.ambient) * n.dot(&self.light).max(0.0)) as f32;
        color.map(|c| c * k)
    }
}

/// Per-pixel world ray directions of a camera (scaled so that s along them is depth Z).
pub struct Rays {
    pub origin: Point3<f64>,
    pub dirs: Vec<Vector3<f64>>,
    pub width: usize,
    pub height: usize,
}

impl Rays {
    pub fn new(cam: &CameraModel) -> Self {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let rot = cam.world_from_camera.rotation;
        let mut dirs = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                dirs.push(rot * cam.ray_camera(u as f64, v as f64));
            }
        }
        Rays {
            origin: cam.camera_center(),
            dirs,
            width: w,
            height: h,
        }
    }
}

/// Pixel rectangle [u0, u1) × [v0, v1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    pub u0: usize,
    pub v0: usize,
    pub u1: usize,
    pub v1: usize,
}

impl PixelRect {
    pub fn is_empty(&self) -> bool {
        self.u0 >= self.u1 || self.v0 >= self.v1
    }
    pub fn union(&self, o: &PixelRect) -> PixelRect {
        if self.is_empty() {
            return *o;
        }
        if o.is_empty() {
            return *self;
        }
        PixelRect {
            u0: self.u0.min(o.u0),
            v0: self.v0.min(o.v0),
            u1: self.u1.max(o.u1),
            v1: self.v1.max(o.v1),
        }
    }
}

/// Screen-space box of a primitive (the whole image when part of it is behind the camera).
pub fn screen_rect(cam: &CameraModel, p: &Primitive) -> PixelRect {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for c in p.bound_corners() {
        match cam.project(&c) {
            Some((u, v)) => {
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
            None => {
                return PixelRect {
                    u0: 0,
                    v0: 0,
                    u1: cam.width as usize,
                    v1: cam.height as usize,
                }
            }
        }
    }
    let clamp = |x: f64, m: f64| x.max(0.0).min(m) as usize;
    PixelRect {
        u0: clamp(lo.0.floor() - 1.0, w),
        v0: clamp(lo.1.floor() - 1.0, h),
        u1: clamp(hi.0.ceil() + 2.0, w),
        v1: clamp(hi.1.ceil() + 2.0, h),
    }
}

/// A cast image without noise: shaded colour, depth Z (mm, INF where nothing), world z of
/// the surface hit and the part index hit (u16::MAX: table or nothing).
#[derive(Clone)]
pub struct Layer {
    pub color: Vec<[f32; 3]>,
    pub depth: Vec<f64>,
    pub world_z: Vec<f64>,
    pub part: Vec<u16>,
}

impl Layer {
    pub fn new(n: usize) -> Self {
        Layer {
            color: vec![[0.0; 3]; n],
            depth: vec![f64::INFINITY; n],
            world_z: vec![f64::NEG_INFINITY; n],
            part: vec![u16::MAX; n],
        }
    }
}

/// Casts the table plane and `prims` into a fresh layer.
pub fn cast_static(
    cam: &CameraModel,
    rays: &Rays,
    shading: &Shading,
    table_z: f64,
    table_color: [u8; 3],
    prims: &[Primitive],
) -> Layer {
    let mut layer = Layer::new(rays.dirs.len());
    let up = Vector3::z();
    let table = shading.shade(table_color.map(|c| c as f32), &up);
    let o = rays.origin;
    for (i, d) in rays.dirs.iter().enumerate() {
        if d.z.abs() > 1e-12 {
            let s = (table_z - o.z) / d.z;
            if s > 0.0 {
                layer.depth[i] = s;
                layer.color[i] = table;
                layer.world_z[i] = table_z;
            }
        }
    }
    for p in prims {
        cast_into(cam, rays, shading, p, &mut layer, None);
    }
    layer
}

/// Casts one primitive over its screen box into `layer` (z-buffered); with `clip`, only
/// inside that rectangle.
pub fn cast_into(
    cam: &CameraModel,
    rays: &Rays,
    shading: &Shading,
    p: &Primitive,
    layer: &mut Layer,
    clip: Option<PixelRect>,
) {
    let mut r = screen_rect(cam, p);
    if let Some(c) = clip {
        r = PixelRect {
            u0: r.u0.max(c.u0),
            v0: r.v0.max(c.v0),
            u1: r.u1.min(c.u1),
            v1: r.v1.min(c.v1),
        };
    }
    let o = rays.origin;
    for v in r.v0..r.v1 {
        for u in r.u0..r.u1 {
            let i = v * rays.width + u;
            let d = &rays.dirs[i];
            if let Some((s, n)) = p.hit(&o, d) {
                if s < layer.depth[i] {
                    layer.depth[i] = s;
                    layer.color[i] = shading.shade(p.color, &n);
                    layer.world_z[i] = o.z + s * d.z;
                    layer.part[i] = p.part;
                }
            }
        }
    }
}
