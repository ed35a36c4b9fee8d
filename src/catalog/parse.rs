//! Catalogue TOML reader (formats.md §1).
//!
//! The text is parsed into toml's spanned document tree (`DeTable`) rather than through serde
//! derive, so that every validation error can name both the field path (`part[3].plane[1]
//! .samples[2]`) and the line it sits on. Validation stops at the first problem: a catalogue
//! is either loaded whole or not at all.

use std::collections::HashMap;
use std::fmt;
use std::ops::Range;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use toml::de::{DeTable, DeValue};

use super::{AxisFeature, Catalog, Grasp, PartType, PlaneFeature, Shape, ShapeKind, Symmetry};

/// The only `format` value this reader accepts.
pub const CATALOG_FORMAT: &str = "teachcell.catalog/1";

/// Tolerance on unit quaternions, normals and directions (formats.md §0, §1).
const UNIT_TOL: f64 = 1e-6;
/// Tolerance, in mm, on samples lying on their feature, and on samples being distinct or
/// non-collinear: below it two samples cannot pin down a line or a plane for the 1e-6 mm
/// relation test of §4.
const SAMPLE_TOL_MM: f64 = 1e-6;

/// One problem with a catalogue. Displayed as `{file}:{line}: {path}: {message}`; the line is
/// left out when unknown and the path when the problem is not tied to a field (syntax errors).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}{}: {}{message}", fmt_line(.line), fmt_path(.path))]
pub struct CatalogError {
    pub file: String,
    /// Field path counted from 0, e.g. `part[3].plane[1].samples[2]`; empty for syntax errors.
    pub path: String,
    /// 1-based line of the field in the TOML text.
    pub line: Option<usize>,
    pub message: String,
}

fn fmt_line(line: &Option<usize>) -> String {
    line.map(|l| format!(":{l}")).unwrap_or_default()
}

fn fmt_path(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("{path}: ")
    }
}

/// Reads and validates a catalogue; `file` is only used to name the source in errors.
pub fn parse_catalog(text: &str, file: &str) -> Result<Catalog, CatalogError> {
    let cx = Cx { text, file };
    let doc = DeTable::parse(text).map_err(|e| CatalogError {
        file: file.to_string(),
        path: String::new(),
        line: e.span().map(|s| cx.line_of(s.start)),
        message: format!("TOML syntax error: {}", e.message()),
    })?;
    let root_value = DeValue::Table(doc.into_inner());
    // The root has no header line, so errors about missing top-level keys carry no line.
    let root = Node {
        value: &root_value,
        path: String::new(),
        line: None,
        start: 0,
    };
    cx.catalog(&root)
}

/// A value in the document together with where it is: its path and its line.
struct Node<'a, 'i> {
    value: &'a DeValue<'i>,
    path: String,
    line: Option<usize>,
    /// Byte offset, used to put plane and axis names in file order.
    start: usize,
}

struct Cx<'t> {
    text: &'t str,
    file: &'t str,
}

type Res<T> = Result<T, CatalogError>;

/// Sample points, each with its node so an error can name the sample.
type Samples<'a, 'i> = Vec<(Node<'a, 'i>, Point3<f64>)>;

impl<'t> Cx<'t> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn err<T>(&self, path: &str, line: Option<usize>, message: impl fmt::Display) -> Res<T> {
        Err(CatalogError {
            file: self.file.to_string(),
            path: path.to_string(),
            line,
            message: message.to_string(),
        })
    }

    fn fail<T>(&self, node: &Node, message: impl fmt::Display) -> Res<T> {
        self.err(&node.path, node.line, message)
    }

    fn node<'a, 'i>(
        &self,
        value: &'a DeValue<'i>,
        path: String,
        span: Range<usize>,
    ) -> Node<'a, 'i> {
        Node {
            value,
            path,
            line: Some(self.line_of(span.start)),
            start: span.start,
        }
    }

    // ---- structural accessors ----

    fn table<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<&'a DeTable<'i>> {
        match node.value {
            DeValue::Table(t) => Ok(t),
            other => self.fail(node, format!("expected a table, found {}", a_type(other))),
        }
    }

    /// An optional field of a table; the line is that of its key, which is where a reader
    /// looks for it even when the value spans several lines.
    fn field<'a, 'i>(&self, parent: &Node<'a, 'i>, key: &str) -> Res<Option<Node<'a, 'i>>> {
        let table = self.table(parent)?;
        Ok(table.get_key_value(key).map(|(k, v)| {
            let path = if parent.path.is_empty() {
                key.to_string()
            } else {
                format!("{}.{key}", parent.path)
            };
            Node {
                value: v.get_ref(),
                path,
                line: Some(self.line_of(k.span().start)),
                start: k.span().start,
            }
        }))
    }

    /// A required field; when it is missing, the error points at the table that lacks it.
    fn req<'a, 'i>(&self, parent: &Node<'a, 'i>, key: &str) -> Res<Node<'a, 'i>> {
        match self.field(parent, key)? {
            Some(n) => Ok(n),
            None => {
                let path = if parent.path.is_empty() {
                    key.to_string()
                } else {
                    format!("{}.{key}", parent.path)
                };
                self.err(&path, parent.line, "missing required field")
            }
        }
    }

    fn array<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<Vec<Node<'a, 'i>>> {
        match node.value {
            DeValue::Array(a) => Ok(a
                .iter()
                .enumerate()
                .map(|(i, v)| self.node(v.get_ref(), format!("{}[{i}]", node.path), v.span()))
                .collect()),
            other => self.fail(node, format!("expected an array, found {}", a_type(other))),
        }
    }

    /// An optional array of tables (`[[part.plane]]` or an inline array); absent means empty.
    fn tables<'a, 'i>(&self, parent: &Node<'a, 'i>, key: &str) -> Res<Vec<Node<'a, 'i>>> {
        let Some(n) = self.field(parent, key)? else {
            return Ok(Vec::new());
        };
        let items = self.array(&n)?;
        for item in &items {
            self.table(item)?;
        }
        Ok(items)
    }

    fn string<'a>(&self, node: &Node<'a, '_>) -> Res<&'a str> {
        match node.value {
            DeValue::String(s) => Ok(s.as_ref()),
            other => self.fail(node, format!("expected a string, found {}", a_type(other))),
        }
    }

    fn name(&self, node: &Node) -> Res<String> {
        let s = self.string(node)?;
        if s.is_empty() {
            return self.fail(node, "must not be empty");
        }
        Ok(s.to_string())
    }

    fn integer(&self, node: &Node) -> Res<i128> {
        match node.value {
            DeValue::Integer(i) => match i128::from_str_radix(i.as_str(), i.radix()) {
                Ok(v) => Ok(v),
                Err(_) => self.fail(node, format!("integer {i} is out of range")),
            },
            other => self.fail(
                node,
                format!("expected an integer, found {}", a_type(other)),
            ),
        }
    }

    /// A finite number; integer literals are accepted (§0) and nan/inf rejected.
    fn number(&self, node: &Node) -> Res<f64> {
        let v = match node.value {
            DeValue::Integer(_) => self.integer(node)? as f64,
            DeValue::Float(f) => match f.as_str().parse::<f64>() {
                Ok(v) => v,
                Err(_) => return self.fail(node, format!("cannot read number {f}")),
            },
            other => return self.fail(node, format!("expected a number, found {}", a_type(other))),
        };
        if !v.is_finite() {
            return self.fail(node, format!("expected a finite number, found {v}"));
        }
        Ok(v)
    }

    fn positive(&self, node: &Node) -> Res<f64> {
        let v = self.number(node)?;
        if v <= 0.0 {
            return self.fail(node, format!("must be positive, found {v}"));
        }
        Ok(v)
    }

    fn numbers<const N: usize>(&self, node: &Node) -> Res<[f64; N]> {
        let items = self.array(node)?;
        if items.len() != N {
            return self.fail(node, format!("expected {N} numbers, found {}", items.len()));
        }
        let mut out = [0.0; N];
        for (o, item) in out.iter_mut().zip(&items) {
            *o = self.number(item)?;
        }
        Ok(out)
    }

    fn point(&self, node: &Node) -> Res<Point3<f64>> {
        let [x, y, z] = self.numbers::<3>(node)?;
        Ok(Point3::new(x, y, z))
    }

    /// A unit vector, kept exactly as written: the tolerance check replaces normalising.
    fn unit(&self, node: &Node) -> Res<Unit<Vector3<f64>>> {
        let [x, y, z] = self.numbers::<3>(node)?;
        let v = Vector3::new(x, y, z);
        let norm = v.norm();
        if (norm - 1.0).abs() > UNIT_TOL {
            return self.fail(
                node,
                format!("must be a unit vector (norm within {UNIT_TOL:e} of 1), found norm {norm}"),
            );
        }
        Ok(Unit::new_unchecked(v))
    }

    fn pose(&self, node: &Node) -> Res<Isometry3<f64>> {
        self.table(node)?;
        let t = self.numbers::<3>(&self.req(node, "t")?)?;
        let qn = self.req(node, "q")?;
        let [w, x, y, z] = self.numbers::<4>(&qn)?;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if (norm - 1.0).abs() > UNIT_TOL {
            return self.fail(
                &qn,
                format!(
                    "quaternion must be unit (norm within {UNIT_TOL:e} of 1), found norm {norm}"
                ),
            );
        }
        Ok(Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::new_unchecked(q),
        ))
    }

    // ---- the catalogue ----

    fn catalog(&self, root: &Node) -> Res<Catalog> {
        let format = self.req(root, "format")?;
        let f = self.string(&format)?;
        if f != CATALOG_FORMAT {
            return self.fail(
                &format,
                format!("expected \"{CATALOG_FORMAT}\", found \"{f}\""),
            );
        }
        let mut types: Vec<PartType> = Vec::new();
        let mut seen: HashMap<String, String> = HashMap::new();
        for part in self.tables(root, "part")? {
            let (ty, name_node) = self.part(&part)?;
            if let Some(first) = seen.get(&ty.name) {
                return self.fail(
                    &name_node,
                    format!("duplicate part type \"{}\" (first at {first})", ty.name),
                );
            }
            seen.insert(ty.name.clone(), name_node.path.clone());
            types.push(ty);
        }
        Ok(Catalog::new(types))
    }

    fn part<'a, 'i>(&self, part: &Node<'a, 'i>) -> Res<(PartType, Node<'a, 'i>)> {
        let type_node = self.req(part, "type")?;
        let name = self.name(&type_node)?;
        let color = self.color(&self.req(part, "color")?)?;
        let mass_kg = match self.field(part, "mass_kg")? {
            Some(n) => Some(self.positive(&n)?),
            None => None,
        };

        // formats.md §1 makes no shape required: a part without one is not rendered and
        // collides with nothing, but its features still take part in inference.
        let shape_nodes = self.tables(part, "shape")?;
        let shapes = shape_nodes
            .iter()
            .map(|s| self.shape(s))
            .collect::<Res<Vec<_>>>()?;

        let mut names: Vec<(usize, String, Node)> = Vec::new();
        let mut planes = Vec::new();
        for n in self.tables(part, "plane")? {
            let (plane, name_node) = self.plane(&n)?;
            names.push((name_node.start, plane.name.clone(), name_node));
            planes.push(plane);
        }
        let mut axes = Vec::new();
        for n in self.tables(part, "axis")? {
            let (axis, name_node) = self.axis(&n)?;
            names.push((name_node.start, axis.name.clone(), name_node));
            axes.push(axis);
        }
        // Planes and axes share a namespace; sorting by position makes the error name the
        // occurrence that comes second in the file, whichever kind it is.
        names.sort_by_key(|(start, _, _)| *start);
        self.unique(&names, "feature name")?;

        let mut grasps = Vec::new();
        let mut grasp_names = Vec::new();
        for n in self.tables(part, "grasp")? {
            let name_node = self.req(&n, "name")?;
            let name = self.name(&name_node)?;
            let part_from_tcp = self.pose(&self.req(&n, "pose")?)?;
            let width_node = self.req(&n, "width")?;
            let width = self.number(&width_node)?;
            if width < 0.0 {
                return self.fail(&width_node, format!("must not be negative, found {width}"));
            }
            grasp_names.push((name_node.start, name.clone(), name_node));
            grasps.push(Grasp {
                name,
                part_from_tcp,
                width,
            });
        }
        self.unique(&grasp_names, "grasp name")?;

        let mut symmetries = Vec::new();
        for n in self.tables(part, "symmetry")? {
            let axis = self.unit(&self.req(&n, "axis")?)?;
            let order_node = self.req(&n, "order")?;
            let order = self.integer(&order_node)?;
            let Ok(order) = u32::try_from(order) else {
                return self.fail(
                    &order_node,
                    format!("must be an integer from 0 to {}, found {order}", u32::MAX),
                );
            };
            symmetries.push(Symmetry { axis, order });
        }

        let ty = PartType {
            name,
            color,
            mass_kg,
            shapes,
            planes,
            axes,
            grasps,
            symmetries,
        };
        Ok((ty, type_node))
    }

    fn unique(&self, names: &[(usize, String, Node)], what: &str) -> Res<()> {
        let mut seen: HashMap<&str, &str> = HashMap::new();
        for (_, name, node) in names {
            if let Some(first) = seen.get(name.as_str()) {
                return self.fail(
                    node,
                    format!("duplicate {what} \"{name}\" (first at {first})"),
                );
            }
            seen.insert(name, &node.path);
        }
        Ok(())
    }

    fn color(&self, node: &Node) -> Res<[u8; 3]> {
        let items = self.array(node)?;
        if items.len() != 3 {
            return self.fail(node, format!("expected 3 integers, found {}", items.len()));
        }
        let mut out = [0u8; 3];
        for (o, item) in out.iter_mut().zip(&items) {
            let v = self.integer(item)?;
            *o = match u8::try_from(v) {
                Ok(c) => c,
                Err(_) => return self.fail(item, format!("must be from 0 to 255, found {v}")),
            };
        }
        Ok(out)
    }

    fn shape(&self, node: &Node) -> Res<Shape> {
        let kind_node = self.req(node, "kind")?;
        let kind = match self.string(&kind_node)? {
            "box" => {
                let size_node = self.req(node, "size")?;
                let size = self.numbers::<3>(&size_node)?;
                for (i, item) in self.array(&size_node)?.iter().enumerate() {
                    if size[i] <= 0.0 {
                        return self.fail(item, format!("must be positive, found {}", size[i]));
                    }
                }
                ShapeKind::Box {
                    size: Vector3::from(size),
                }
            }
            "cylinder" => ShapeKind::Cylinder {
                radius: self.positive(&self.req(node, "radius")?)?,
                length: self.positive(&self.req(node, "length")?)?,
            },
            other => {
                return self.fail(
                    &kind_node,
                    format!("unknown shape kind \"{other}\" (expected \"box\" or \"cylinder\")"),
                )
            }
        };
        let part_from_shape = match self.field(node, "pose")? {
            Some(p) => self.pose(&p)?,
            None => Isometry3::identity(),
        };
        Ok(Shape {
            kind,
            part_from_shape,
        })
    }

    /// The `samples` array of a feature, with each sample's node for error reporting.
    fn sample_points<'a, 'i>(
        &self,
        feature: &Node<'a, 'i>,
        min: usize,
    ) -> Res<(Node<'a, 'i>, Samples<'a, 'i>)> {
        let node = self.req(feature, "samples")?;
        let items = self.array(&node)?;
        if items.len() < min {
            return self.fail(
                &node,
                format!("needs at least {min} samples, found {}", items.len()),
            );
        }
        let mut out = Vec::with_capacity(items.len());
        for item in items {
            let p = self.point(&item)?;
            out.push((item, p));
        }
        Ok((node, out))
    }

    fn plane<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<(PlaneFeature, Node<'a, 'i>)> {
        let name_node = self.req(node, "name")?;
        let name = self.name(&name_node)?;
        let normal = self.unit(&self.req(node, "normal")?)?;
        let point = self.point(&self.req(node, "point")?)?;
        let (samples_node, samples) = self.sample_points(node, 3)?;
        for (sn, s) in &samples {
            let dist = normal.dot(&(s - point));
            if dist.abs() > SAMPLE_TOL_MM {
                return self.fail(
                    sn,
                    format!("sample is {dist} mm off its plane (tolerance {SAMPLE_TOL_MM:e} mm)"),
                );
            }
        }
        let pts: Vec<Point3<f64>> = samples.iter().map(|(_, p)| *p).collect();
        if spread_off_line(&pts) <= SAMPLE_TOL_MM {
            return self.fail(
                &samples_node,
                format!("samples are collinear (all within {SAMPLE_TOL_MM:e} mm of one line)"),
            );
        }
        Ok((
            PlaneFeature {
                name,
                normal,
                point,
                samples: pts,
            },
            name_node,
        ))
    }

    fn axis<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<(AxisFeature, Node<'a, 'i>)> {
        let name_node = self.req(node, "name")?;
        let name = self.name(&name_node)?;
        let point = self.point(&self.req(node, "point")?)?;
        let direction = self.unit(&self.req(node, "direction")?)?;
        let (samples_node, samples) = self.sample_points(node, 2)?;
        for (sn, s) in &samples {
            let dist = (s - point).cross(&direction).norm();
            if dist > SAMPLE_TOL_MM {
                return self.fail(
                    sn,
                    format!("sample is {dist} mm off its axis (tolerance {SAMPLE_TOL_MM:e} mm)"),
                );
            }
        }
        let pts: Vec<Point3<f64>> = samples.iter().map(|(_, p)| *p).collect();
        if farthest_from(&pts, 0).1 <= SAMPLE_TOL_MM {
            return self.fail(
                &samples_node,
                format!("needs 2 distinct samples (more than {SAMPLE_TOL_MM:e} mm apart)"),
            );
        }
        Ok((
            AxisFeature {
                name,
                point,
                direction,
                samples: pts,
            },
            name_node,
        ))
    }
}

/// A TOML type with its article, for messages.
fn a_type(v: &DeValue) -> &'static str {
    match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a float",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a datetime",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

/// Index of, and distance to, the point farthest from `pts[from]`.
fn farthest_from(pts: &[Point3<f64>], from: usize) -> (usize, f64) {
    let mut best = (from, 0.0);
    for (i, p) in pts.iter().enumerate() {
        let d = (p - pts[from]).norm();
        if d > best.1 {
            best = (i, d);
        }
    }
    best
}

/// Largest distance of any point from the line through a far-apart pair of them (the point
/// farthest from the first, and the point farthest from that one); 0 when all coincide.
/// Anchoring the line on a far pair keeps the test well conditioned in any sample order.
fn spread_off_line(pts: &[Point3<f64>]) -> f64 {
    if pts.is_empty() {
        return 0.0;
    }
    let (a, da) = farthest_from(pts, 0);
    if da == 0.0 {
        return 0.0;
    }
    let (b, db) = farthest_from(pts, a);
    let dir = (pts[b] - pts[a]) / db;
    pts.iter()
        .map(|p| (p - pts[a]).cross(&dir).norm())
        .fold(0.0, f64::max)
}
