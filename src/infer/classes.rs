//! Coplanarity and colinearity are equivalence relations on infinite planes and lines, so
//! the chosen relations partition the features into classes. Refinement constrains only a
//! spanning set of each class (linear in the class size, though the relations a class
//! implies grow with its square), and reporting scans every feature pair for what holds
//! exactly at the final poses, so implied relations are listed too.

use super::problem::Problem;
use super::refine::EXACT_MM;
use super::sparse::IndexMap;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use crate::graph::errors::{cos_surely_over, pair_abs_cos, pair_angle, pair_offset, WorldFeatures};
use crate::graph::Candidate;

fn find(parent: &mut [usize], i: usize) -> usize {
    let mut r = i;
    while parent[r] != r {
        r = parent[r];
    }
    let mut j = i;
    while parent[j] != r {
        let next = parent[j];
        parent[j] = r;
        j = next;
    }
    r
}

/// Joins the classes of a and b, under the smaller root: classes keep the order in which
/// their first features were met.
fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb)] = ra.min(rb);
    }
}

/// Whether two features (part, kind, feature) are in one class of the relations `rels`:
/// joined through any chain of them, so that a relation between the two is implied.
pub(super) fn connected(
    rels: &[Candidate],
    from: (usize, RelationKind, usize),
    to: (usize, RelationKind, usize),
) -> bool {
    let mut ids: IndexMap<(usize, RelationKind, usize), usize> = IndexMap::default();
    let mut parent: Vec<usize> = Vec::new();
    let mut id = |key, parent: &mut Vec<usize>| {
        *ids.entry(key).or_insert_with(|| {
            parent.push(parent.len());
            parent.len() - 1
        })
    };
    let (f, t) = (id(from, &mut parent), id(to, &mut parent));
    for c in rels {
        if c.pair.kind != from.1 {
            continue;
        }
        let a = id((c.a, c.pair.kind, c.pair.fa), &mut parent);
        let b = id((c.b, c.pair.kind, c.pair.fb), &mut parent);
        union(&mut parent, a, b);
    }
    find(&mut parent, f) == find(&mut parent, t)
}

/// A spanning set of constraints equivalent to `chosen`: per class, every member joined to
/// the class's member on a fixed part when there is one, else to its first member.
pub fn spanning(p: &Problem, chosen: &[Candidate]) -> Vec<Candidate> {
    // Sized for every relation's two features being new: part k's admission asks this
    // after each relation it takes, and growing the table was most of the cost.
    let mut ids: IndexMap<(usize, RelationKind, usize), usize> =
        IndexMap::with_capacity_and_hasher(2 * chosen.len(), Default::default());
    let mut nodes: Vec<(usize, RelationKind, usize)> = Vec::with_capacity(2 * chosen.len());
    let mut id = |key: (usize, RelationKind, usize), nodes: &mut Vec<_>| {
        *ids.entry(key).or_insert_with(|| {
            nodes.push(key);
            nodes.len() - 1
        })
    };
    let mut edges = Vec::with_capacity(chosen.len());
    for c in chosen {
        let a = id((c.a, c.pair.kind, c.pair.fa), &mut nodes);
        let b = id((c.b, c.pair.kind, c.pair.fb), &mut nodes);
        edges.push((a, b));
    }
    let mut parent: Vec<usize> = (0..nodes.len()).collect();
    for &(a, b) in &edges {
        union(&mut parent, a, b);
    }
    // Classes in the order of their roots, each one's members in node order.
    let mut by_root: Vec<(usize, usize)> = (0..nodes.len())
        .map(|i| (find(&mut parent, i), i))
        .collect();
    by_root.sort_unstable();
    let mut out = Vec::new();
    for class in by_root.chunk_by(|x, y| x.0 == y.0) {
        let members = || class.iter().map(|&(_, m)| m);
        let root = members()
            .find(|&m| p.var[nodes[m].0].is_none())
            .unwrap_or(class[0].1);
        for m in members() {
            if m == root {
                continue;
            }
            // Joined to the root; a member on the root's own part (two faces of one part in
            // one class) is joined to a member on another part instead, so that it is
            // constrained too — rigidly coplanar faces make that redundant, contradictory
            // ones make the refinement see the contradiction.
            let partner = if nodes[m].0 != nodes[root].0 {
                Some(root)
            } else {
                members().find(|&o| nodes[o].0 != nodes[m].0)
            };
            let Some(q) = partner else { continue };
            let ((pm, kind, fm), (pq, _, fq)) = (nodes[m], nodes[q]);
            if p.var[pm].is_none() && p.var[pq].is_none() {
                continue;
            }
            let (a, fa, b, fb) = if pq < pm {
                (pq, fq, pm, fm)
            } else {
                (pm, fm, pq, fq)
            };
            out.push(Candidate {
                a,
                b,
                pair: FeaturePair { kind, fa, fb },
            });
        }
    }
    out
}

/// The feature classes of the relations one part has taken, the other parts held
/// (`Problem::only_free`): what tells part k's admission whether a relation it takes
/// changes the constraints of its refit, without forming `spanning` again after each one.
///
/// Every relation touches part k and every other part is held, so each class holds a
/// feature of a held part, and `spanning` takes the first of those (in the order it meets
/// features) as the class's root. It joins each of the class's features on k to the
/// root; a feature of another held part gets no constraint (both ends held); another
/// feature of the root's own part is joined to the class's first member off that part,
/// which is on k (the relation that brought the root in brought its k end beside it). So:
/// - a relation whose feature on k is new adds a constraint;
/// - one that merges two classes moves one class's k features to the other's root;
/// - one whose two features are in one class already changes nothing;
/// - one whose feature on k is in a class and whose other feature is new changes
///   nothing unless that feature is on the root's part.
#[derive(Debug, Clone)]
pub(super) struct PartClasses {
    k: usize,
    /// Features in the order `spanning` meets them: each relation's a, then its b.
    nodes: Vec<(usize, RelationKind, usize)>,
    parent: Vec<usize>,
    /// For each class (by its `find` root), its first feature not on part k.
    root: Vec<Option<usize>>,
}

impl PartClasses {
    pub(super) fn new(k: usize) -> Self {
        PartClasses {
            k,
            nodes: Vec::new(),
            parent: Vec::new(),
            root: Vec::new(),
        }
    }

    fn node(&self, key: (usize, RelationKind, usize)) -> Option<usize> {
        self.nodes.iter().position(|&n| n == key)
    }

    /// Whether taking `c` leaves `spanning` of the relations taken so far as it is.
    pub(super) fn leaves_constraints(&mut self, c: &Candidate) -> bool {
        let (a, b) = ((c.a, c.pair.kind, c.pair.fa), (c.b, c.pair.kind, c.pair.fb));
        let (on_k, other) = if c.a == self.k { (a, b) } else { (b, a) };
        let Some(i) = self.node(on_k) else {
            return false;
        };
        let ri = find(&mut self.parent, i);
        match self.node(other) {
            Some(j) => ri == find(&mut self.parent, j),
            None => self.root[ri].is_some_and(|r| self.nodes[r].0 != other.0),
        }
    }

    pub(super) fn add(&mut self, c: &Candidate) {
        let ends = [(c.a, c.pair.kind, c.pair.fa), (c.b, c.pair.kind, c.pair.fb)];
        let [i, j] = ends.map(|key| {
            self.node(key).unwrap_or_else(|| {
                let id = self.nodes.len();
                self.nodes.push(key);
                self.parent.push(id);
                self.root.push((key.0 != self.k).then_some(id));
                id
            })
        });
        let (ri, rj) = (find(&mut self.parent, i), find(&mut self.parent, j));
        if ri != rj {
            // `union`'s rule: the class keeps the smaller root.
            let (keep, gone) = (ri.min(rj), ri.max(rj));
            self.parent[gone] = keep;
            self.root[keep] = match (self.root[keep], self.root[gone]) {
                (Some(x), Some(y)) => Some(x.min(y)),
                (x, y) => x.or(y),
            };
        }
    }
}

/// Every same-kind feature pair on two parts (not both fixed) whose two-way residual at `x`
/// is at most `EXACT_MM`.
pub fn exact_relations(p: &Problem, x: &[Pose]) -> Vec<Candidate> {
    let world: Vec<WorldFeatures> = (0..p.n())
        .map(|i| WorldFeatures::new(p.type_of(i), &x[i]))
        .collect();
    let mut out = Vec::new();
    let not_parallel = cos_surely_over(1e-5);
    for a in 0..p.n() {
        for b in a + 1..p.n() {
            if p.var[a].is_none() && p.var[b].is_none() {
                continue;
            }
            for kind in [RelationKind::Coplanar, RelationKind::Colinear] {
                for fa in 0..world[a].count(kind) {
                    for fb in 0..world[b].count(kind) {
                        let pair = FeaturePair { kind, fa, fb };
                        if pair_abs_cos(&world[a], &world[b], pair) < not_parallel {
                            continue;
                        }
                        // Cheap prefilter, the offset before the arccosine; the exact
                        // two-way test decides.
                        if pair_offset(&world[a], &world[b], pair) > 1e-3
                            || pair_angle(&world[a], &world[b], pair) > 1e-5
                        {
                            continue;
                        }
                        let c = Candidate { a, b, pair };
                        if p.relation_residual(&c, x) <= EXACT_MM {
                            out.push(c);
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parse_catalog;
    use crate::scene::{Scene, ScenePart};
    use nalgebra::Isometry3;

    /// The kit's catalogue and a scene of its parts (id, type, fixed), all at the origin.
    fn kit_scene(parts: &[(&str, &str, bool)]) -> (crate::catalog::Catalog, Scene) {
        let cat =
            parse_catalog(include_str!("../../config/parts.toml"), "config/parts.toml").unwrap();
        let parts = parts
            .iter()
            .map(|&(id, t, fixed)| ScenePart {
                id: id.into(),
                type_name: t.into(),
                type_index: cat.type_index(t).unwrap(),
                fixed,
                world_from_part: Isometry3::identity(),
                sigma_t: 2.0,
                sigma_r_deg: 2.0,
                truth: None,
            })
            .collect();
        (cat, Scene { parts })
    }

    proptest::proptest! {
        /// `PartClasses` says a relation changes part k's constraints exactly when
        /// `spanning` of the relations so far changes, over random relations of part k
        /// with the plate, a cube and two sticks, faces of one partner in one class with
        /// k's face included.
        #[test]
        fn part_classes_agree_with_spanning(
            picks in proptest::collection::vec((0usize..4, proptest::bool::ANY, 0usize..64, 0usize..64), 1..24)
        ) {
            let (cat, scene) = kit_scene(&[
                ("plate", "baseplate", true),
                ("a", "stick3", false),
                ("k", "cube", false),
                ("b", "stick5", false),
                ("c", "cube", false),
            ]);
            let k = 2;
            let p = Problem::new(&cat, &scene).only_free(k);
            let count = |i: usize, kind| {
                let t = &cat.types[scene.parts[i].type_index];
                match kind {
                    RelationKind::Coplanar => t.planes.len(),
                    RelationKind::Colinear => t.axes.len(),
                }
            };
            let mut classes = PartClasses::new(k);
            let mut taken: Vec<Candidate> = Vec::new();
            for (other, plane, fk, fo) in picks {
                let j = [0, 1, 3, 4][other];
                let kind = if plane { RelationKind::Coplanar } else { RelationKind::Colinear };
                // Few features, so that relations meet in classes often.
                let (fk, fo) = (fk % count(k, kind).min(3), fo % count(j, kind).min(3));
                let c = if j < k {
                    Candidate { a: j, b: k, pair: FeaturePair { kind, fa: fo, fb: fk } }
                } else {
                    Candidate { a: k, b: j, pair: FeaturePair { kind, fa: fk, fb: fo } }
                };
                let before = spanning(&p, &taken);
                taken.push(c);
                let unchanged = spanning(&p, &taken) == before;
                proptest::prop_assert_eq!(classes.leaves_constraints(&c), unchanged, "{:?}", taken);
                classes.add(&c);
            }
        }
    }

    #[test]
    fn spanning_constrains_every_member_of_a_class() {
        let (cat, scene) = kit_scene(&[
            ("plate", "baseplate", true),
            ("a", "cube", false),
            ("b", "stick3", false),
        ]);
        let p = Problem::new(&cat, &scene);
        let plane = |t: &str, n: &str| {
            cat.types[cat.type_index(t).unwrap()]
                .planes
                .iter()
                .position(|f| f.name == n)
                .unwrap()
        };
        let rel = |a, fa, b, fb| Candidate {
            a,
            b,
            pair: FeaturePair {
                kind: RelationKind::Coplanar,
                fa,
                fb,
            },
        };
        // A chain of three flush faces and the plate: 3 constraints, every part reached.
        let chosen = vec![
            rel(0, plane("baseplate", "top"), 1, plane("cube", "bottom")),
            rel(1, plane("cube", "bottom"), 2, plane("stick3", "bottom")),
            rel(0, plane("baseplate", "top"), 2, plane("stick3", "bottom")),
        ];
        let s = spanning(&p, &chosen);
        assert_eq!(s.len(), 2);
        assert!(s.iter().all(|c| c.a == 0));
        // Two faces of the cube in one class with the stick's bottom: both get a constraint.
        let chosen = vec![
            rel(1, plane("cube", "top"), 2, plane("stick3", "bottom")),
            rel(1, plane("cube", "bottom"), 2, plane("stick3", "bottom")),
        ];
        let s = spanning(&p, &chosen);
        assert_eq!(s.len(), 2, "{s:?}");
    }
}
