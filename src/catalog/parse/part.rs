//! The catalogue's structure (formats.md §1): its format, its part types with colour,
//! mass, shapes, grasps and symmetries, and the names that must be unique. The rules that
//! span a part, not one value, are checked here.

use std::collections::HashMap;

use nalgebra::{Isometry3, Vector3};

use super::{Doc, Node, Res, CATALOG_FORMAT};
use crate::catalog::{Catalog, Grasp, PartType, Shape, ShapeKind, Symmetry};

impl<'t> Doc<'t> {
    pub(super) fn catalog(&self, root: &Node) -> Res<Catalog> {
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
}
