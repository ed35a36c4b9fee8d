//! The direction a part goes in along, from the relations recognised between it and the
//! parts already there: a colinear relation gives the axis (a shaft enters its hole along
//! it), coplanar faces in contact give the normal (a part is set down onto its support).
//! The sign is the one that moves the part towards every face it comes to rest on and away
//! from none: d · n ≤ 0 for the outward normal n of each supporting face.

use crate::catalog::Catalog;
use crate::geometry::collision::{part_obbs, penetration};
use crate::geometry::{Pose, RelationKind};
use crate::scene::InferenceResult;
use nalgebra::{Unit, Vector3};

/// Faces farther apart than this are coplanar but not in contact, mm.
const TOUCH_MM: f64 = 0.5;
/// Slack on d · n ≤ 0 (sliding along a face it touches is allowed).
const SLIDE_TOL: f64 = 1e-6;

/// Why a part goes in the way it does.
#[derive(Debug, Clone)]
pub struct Insertion {
    /// Unit direction the part moves in, world frame.
    pub direction: Unit<Vector3<f64>>,
    /// The relations to parts already there behind it, in words.
    pub relations: Vec<String>,
    /// Whether a colinear relation fixed the axis (else contact normals or the default).
    pub from_axis: bool,
}

/// The insertion of `part` (index into `result.parts`) given the parts in `present`
/// (indices, fixed ones included). Errors say which contacts leave no way in.
pub fn insertion(
    catalog: &Catalog,
    result: &InferenceResult,
    part: usize,
    present: &[usize],
) -> Result<Insertion, String> {
    let me = &result.parts[part];
    let pose_of = |i: usize| result.parts[i].world_from_part;
    let ty_of = |i: usize| {
        catalog
            .type_index(&result.parts[i].type_name)
            .map(|t| &catalog.types[t])
    };
    let my_ty = ty_of(part).ok_or_else(|| format!("unknown type {}", me.type_name))?;
    let index_of = |id: &str| result.parts.iter().position(|p| p.id == id);

    // (world axis, parts overlap (a shaft in a hole), the relation).
    let mut axes: Vec<(Vector3<f64>, bool, String)> = Vec::new();
    // Outward normals of the faces the part comes to rest against.
    let mut normals: Vec<Vector3<f64>> = Vec::new();
    let mut relations = Vec::new();
    for r in &result.relations {
        let (mine, other) = if r.a.part == me.id {
            (&r.a, &r.b)
        } else if r.b.part == me.id {
            (&r.b, &r.a)
        } else {
            continue;
        };
        let Some(o) = index_of(&other.part) else {
            continue;
        };
        if !present.contains(&o) {
            continue;
        }
        let Some(oty) = ty_of(o) else { continue };
        match r.kind {
            RelationKind::Colinear => {
                let Some(ax) = oty.axes.iter().find(|a| a.name == other.feature) else {
                    continue;
                };
                // Coaxial holes of parts apart from each other join nothing.
                let depth = depth(&pose_of(part), my_ty, &pose_of(o), oty);
                if depth <= -TOUCH_MM {
                    continue;
                }
                axes.push((
                    pose_of(o).rotation * ax.direction.into_inner(),
                    depth > TOUCH_MM,
                    r.to_string(),
                ));
            }
            RelationKind::Coplanar => {
                let (Some(pm), Some(po)) = (
                    my_ty.planes.iter().find(|p| p.name == mine.feature),
                    oty.planes.iter().find(|p| p.name == other.feature),
                ) else {
                    continue;
                };
                let nm = pose_of(part).rotation * pm.normal.into_inner();
                let no = pose_of(o).rotation * po.normal.into_inner();
                // Flush faces (normals alike) are a relation but not a support.
                if nm.dot(&no) > -0.5 || depth(&pose_of(part), my_ty, &pose_of(o), oty) <= -TOUCH_MM
                {
                    continue;
                }
                normals.push(no);
                relations.push(r.to_string());
            }
        }
    }

    let clear = |d: &Vector3<f64>| normals.iter().all(|n| d.dot(n) <= SLIDE_TOL);
    let down = -Vector3::z();
    let axes_empty = axes.is_empty();
    let mut candidates: Vec<(Vector3<f64>, bool)> = Vec::new();
    // A shaft in its hole before axes of parts that only touch, then the most vertical.
    axes.sort_by(|a, b| {
        (b.1, b.0.z.abs())
            .partial_cmp(&(a.1, a.0.z.abs()))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut axis_relations = Vec::new();
    if let Some((a, _, _)) = axes.first() {
        let a = *a;
        axis_relations = axes
            .iter()
            .filter(|(b, _, _)| b.cross(&a).norm() < 1e-6)
            .map(|(_, _, r)| r.clone())
            .collect();
        // Towards the supports when there are any; else from above.
        let toward = |d: &Vector3<f64>| normals.iter().map(|n| -d.dot(n)).sum::<f64>();
        let mut pair = [a, -a];
        pair.sort_by(|x, y| {
            let kx = (toward(x), x.dot(&down));
            let ky = (toward(y), y.dot(&down));
            ky.partial_cmp(&kx).unwrap_or(std::cmp::Ordering::Equal)
        });
        candidates.extend(pair.iter().map(|d| (*d, true)));
    }
    // Onto each support, the most nearly downward first; then onto all of them at once.
    let mut onto: Vec<Vector3<f64>> = normals.iter().map(|n| -n).collect();
    onto.sort_by(|x, y| y.dot(&down).partial_cmp(&x.dot(&down)).unwrap());
    candidates.extend(onto.into_iter().map(|d| (d, false)));
    let sum: Vector3<f64> = normals.iter().map(|n| -n).sum();
    if sum.norm() > 1e-9 {
        candidates.push((sum.normalize(), false));
    }
    if normals.is_empty() && axes_empty {
        candidates.push((down, false));
    }
    for (d, from_axis) in candidates {
        if clear(&d) {
            let mut used = if from_axis {
                axis_relations
            } else {
                Vec::new()
            };
            used.extend(relations);
            return Ok(Insertion {
                direction: Unit::new_normalize(d),
                relations: used,
                from_axis,
            });
        }
    }
    Err(format!(
        "no insertion direction clears the faces it rests on ({})",
        relations.join(", ")
    ))
}

/// The deepest penetration between the two parts' shapes: > 0 overlapping, about 0
/// touching, < 0 apart (by at least that much).
fn depth(a: &Pose, ta: &crate::catalog::PartType, b: &Pose, tb: &crate::catalog::PartType) -> f64 {
    let oa = part_obbs(a, ta);
    let ob = part_obbs(b, tb);
    oa.iter()
        .flat_map(|x| ob.iter().map(move |y| penetration(x, y)))
        .fold(f64::NEG_INFINITY, f64::max)
}
