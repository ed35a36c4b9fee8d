//! Planar and linear features with their samples: each sample on its feature, and enough
//! of them spread out to pin it down. The geometry of those tests is kept beside them so the
//! tolerances they share are read in one place.

use nalgebra::Point3;

use super::{Doc, Node, Res, Samples, SAMPLE_TOL_MM};
use crate::catalog::{AxisFeature, PlaneFeature};

impl<'t> Doc<'t> {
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

    pub(super) fn plane<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<(PlaneFeature, Node<'a, 'i>)> {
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
                    format!(
                        "sample is {dist:.3e} mm off its plane (tolerance {SAMPLE_TOL_MM:e} mm)"
                    ),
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

    pub(super) fn axis<'a, 'i>(&self, node: &Node<'a, 'i>) -> Res<(AxisFeature, Node<'a, 'i>)> {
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
                    format!(
                        "sample is {dist:.3e} mm off its axis (tolerance {SAMPLE_TOL_MM:e} mm)"
                    ),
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
