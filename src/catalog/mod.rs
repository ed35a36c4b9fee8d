//! The part catalogue (formats.md §1): part types with their shapes, planar and linear
//! features, grasps and symmetries. These types are the vocabulary the rest of the crate
//! uses; `parse` turns catalogue TOML into them and validates every rule of the spec.

mod parse;
mod symmetry;

pub use parse::{parse_catalog, parse_catalog_noting, CatalogError};

use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// A whole catalogue: every part type, in file order.
#[derive(Debug, Clone)]
pub struct Catalog {
    pub types: Vec<PartType>,
    /// The scale over which the offsets between unrelated features spread, mm: the
    /// largest dimension of any part — the base, where there is one, which bounds the
    /// scene (`infer::gain`).
    pub spread_mm: f64,
    /// Per type, per axis: how many of the type's axes are parallel to it, itself
    /// included — the places on that part another could have been put on the same
    /// footing (a base plate's grid of holes; `infer::gain`).
    pub axis_copies: Vec<Vec<usize>>,
    /// Per type, its largest dimension, mm: the scale over which another part could be
    /// put on it (`infer::gain`); `spread_mm` is the largest of them.
    pub size_mm: Vec<f64>,
    /// The natural logarithms of `spread_mm` and `size_mm`: `infer::gain` weighs every
    /// judgement of a candidate by them.
    pub ln_spread_mm: f64,
    pub ln_size_mm: Vec<f64>,
}

impl Catalog {
    pub fn new(types: Vec<PartType>) -> Catalog {
        let axis_copies = types.iter().map(axis_copies).collect();
        let size_mm: Vec<f64> = types.iter().map(size_mm).collect();
        let spread_mm = size_mm.iter().copied().fold(1.0, f64::max);
        Catalog {
            spread_mm,
            ln_spread_mm: spread_mm.ln(),
            ln_size_mm: size_mm.iter().map(|s| s.ln()).collect(),
            size_mm,
            types,
            axis_copies,
        }
    }

    /// Index of a part type by its name.
    pub fn type_index(&self, name: &str) -> Option<usize> {
        self.types.iter().position(|t| t.name == name)
    }
}

#[derive(Debug, Clone)]
pub struct PartType {
    pub name: String,
    /// Nominal sRGB colour.
    pub color: [u8; 3],
    pub mass_kg: Option<f64>,
    pub shapes: Vec<Shape>,
    pub planes: Vec<PlaneFeature>,
    pub axes: Vec<AxisFeature>,
    pub grasps: Vec<Grasp>,
    pub symmetries: Vec<Symmetry>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ShapeKind {
    /// Full extents, centred on the shape's pose.
    Box { size: Vector3<f64> },
    /// Centred on the shape's pose, axis along its z.
    Cylinder { radius: f64, length: f64 },
}

#[derive(Debug, Clone)]
pub struct Shape {
    pub kind: ShapeKind,
    pub part_from_shape: Isometry3<f64>,
}

/// A planar feature in part coordinates: n·x + d = 0 with d = −n·point.
#[derive(Debug, Clone)]
pub struct PlaneFeature {
    pub name: String,
    /// Unit, pointing out of the material.
    pub normal: Unit<Vector3<f64>>,
    pub point: Point3<f64>,
    pub samples: Vec<Point3<f64>>,
}

impl PlaneFeature {
    pub fn offset(&self) -> f64 {
        -self.normal.dot(&self.point.coords)
    }
}

/// A linear feature (hole, shaft) in part coordinates.
#[derive(Debug, Clone)]
pub struct AxisFeature {
    pub name: String,
    pub point: Point3<f64>,
    pub direction: Unit<Vector3<f64>>,
    pub samples: Vec<Point3<f64>>,
}

#[derive(Debug, Clone)]
pub struct Grasp {
    pub name: String,
    pub part_from_tcp: Isometry3<f64>,
    /// Finger opening at the grasp, mm.
    pub width: f64,
}

/// Rotations about `axis` (through the part origin) by multiples of 360°/order that map the
/// part onto itself; order 0 means any angle.
#[derive(Debug, Clone)]
pub struct Symmetry {
    pub axis: Unit<Vector3<f64>>,
    pub order: u32,
}

/// Axes count as parallel within this cosine (0.08°): the catalogue's holes are parallel
/// by construction, so this only absorbs rounding in the file.
const PARALLEL_COS: f64 = 0.999_999;

fn axis_copies(t: &PartType) -> Vec<usize> {
    t.axes
        .iter()
        .map(|a| {
            t.axes
                .iter()
                .filter(|b| a.direction.dot(&b.direction).abs() > PARALLEL_COS)
                .count()
        })
        .collect()
}

/// The largest dimension of any of the type's solids, or side of the box around its
/// feature samples, mm (at least 1).
fn size_mm(t: &PartType) -> f64 {
    let mut out: f64 = 1.0;
    for s in &t.shapes {
        let d = match &s.kind {
            ShapeKind::Box { size } => size.max(),
            ShapeKind::Cylinder { radius, length } => length.max(2.0 * radius),
        };
        out = out.max(d);
    }
    let mut lo = nalgebra::Vector3::repeat(f64::INFINITY);
    let mut hi = -lo;
    for q in t
        .planes
        .iter()
        .flat_map(|f| &f.samples)
        .chain(t.axes.iter().flat_map(|f| &f.samples))
    {
        lo = lo.inf(&q.coords);
        hi = hi.sup(&q.coords);
    }
    if lo.x <= hi.x {
        out = out.max((hi - lo).max());
    }
    out
}
