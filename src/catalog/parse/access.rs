//! Reading one value of the document as what the spec asks for (a table, a field, a name,
//! a finite number, a unit vector, a pose), each failure naming the field and its line.
//! Every rule of formats.md §0 about values lives here once, not at each field that uses it.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use toml::de::{DeTable, DeValue};

use super::{Cx, Node, Res, UNIT_TOL};

impl<'t> Cx<'t> {
    pub(super) fn table<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<&'a DeTable<'i>> {
        match node.value {
            DeValue::Table(t) => Ok(t),
            other => self.fail(node, format!("expected a table, found {}", a_type(other))),
        }
    }

    /// An optional field of a table; the line is that of its key, which is where a reader
    /// looks for it even when the value spans several lines.
    pub(super) fn field<'a, 'i>(
        &self,
        parent: &Node<'a, 'i>,
        key: &str,
    ) -> Res<Option<Node<'a, 'i>>> {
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
    pub(super) fn req<'a, 'i>(&self, parent: &Node<'a, 'i>, key: &str) -> Res<Node<'a, 'i>> {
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

    pub(super) fn array<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<Vec<Node<'a, 'i>>> {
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
    pub(super) fn tables<'a, 'i>(
        &self,
        parent: &Node<'a, 'i>,
        key: &str,
    ) -> Res<Vec<Node<'a, 'i>>> {
        let Some(n) = self.field(parent, key)? else {
            return Ok(Vec::new());
        };
        let items = self.array(&n)?;
        for item in &items {
            self.table(item)?;
        }
        Ok(items)
    }

    pub(super) fn string<'a>(&self, node: &Node<'a, '_>) -> Res<&'a str> {
        match node.value {
            DeValue::String(s) => Ok(s.as_ref()),
            other => self.fail(node, format!("expected a string, found {}", a_type(other))),
        }
    }

    pub(super) fn name(&self, node: &Node) -> Res<String> {
        let s = self.string(node)?;
        if s.is_empty() {
            return self.fail(node, "must not be empty");
        }
        Ok(s.to_string())
    }

    pub(super) fn integer(&self, node: &Node) -> Res<i128> {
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
    pub(super) fn number(&self, node: &Node) -> Res<f64> {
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

    pub(super) fn positive(&self, node: &Node) -> Res<f64> {
        let v = self.number(node)?;
        if v <= 0.0 {
            return self.fail(node, format!("must be positive, found {v}"));
        }
        Ok(v)
    }

    pub(super) fn numbers<const N: usize>(&self, node: &Node) -> Res<[f64; N]> {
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

    pub(super) fn point(&self, node: &Node) -> Res<Point3<f64>> {
        let [x, y, z] = self.numbers::<3>(node)?;
        Ok(Point3::new(x, y, z))
    }

    /// A unit vector, kept exactly as written: the tolerance check replaces normalising.
    pub(super) fn unit(&self, node: &Node) -> Res<Unit<Vector3<f64>>> {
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

    pub(super) fn pose(&self, node: &Node) -> Res<Isometry3<f64>> {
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
