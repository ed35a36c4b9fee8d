//! The assembly graph's discrete part: candidate relations between the features of every
//! part pair (gated against the observation noise), the relation graph of contradictions
//! within each part pair, and its clique partition.
//!
//! The gate: a candidate is kept when its angular and offset errors at the observed poses
//! are both within `gate_k` standard deviations predicted from the two parts' observation
//! noise (see `errors`). Its cost in missed true relations is measured by `teachcell eval`.

mod compat;
pub mod contact;
pub mod errors;

pub(crate) use compat::any_perpendicular;
pub use compat::CompatCache;

use crate::catalog::Catalog;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use crate::scene::Scene;
use errors::{GateNoise, PartNoise, WorldFeatures};

/// A candidate relation between feature `pair.fa` of part `a` and `pair.fb` of part `b`
/// (part indices into the scene, a < b).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Candidate {
    pub a: usize,
    pub b: usize,
    pub pair: FeaturePair,
}

/// The candidates of one part pair and the relation graph among them.
#[derive(Debug, Clone)]
pub struct PairGroup {
    pub a: usize,
    pub b: usize,
    /// Indices into `Graph::candidates`.
    pub members: Vec<usize>,
    /// Contradiction edges, as positions within `members`, each (i, j) with i < j.
    pub edges: Vec<(usize, usize)>,
    /// A clique partition of the relation graph (positions within `members`): at most one
    /// relation of a clique may hold.
    pub cliques: Vec<Vec<usize>>,
}

impl PairGroup {
    pub fn contradicts(&self, i: usize, j: usize) -> bool {
        let key = if i < j { (i, j) } else { (j, i) };
        self.edges.binary_search(&key).is_ok()
    }
}

#[derive(Debug, Clone, Default)]
pub struct Graph {
    pub candidates: Vec<Candidate>,
    pub groups: Vec<PairGroup>,
    /// For each candidate, its group.
    pub group_of: Vec<usize>,
    /// For each candidate, its position within its group's `members`.
    pub slot: Vec<usize>,
    /// For each candidate, whether it can hold without solids interpenetrating
    /// (`contact`), judged at the poses the graph was built at.
    pub plausible: Vec<bool>,
    /// For each part, the candidates touching it, in increasing order.
    pub by_part: Vec<Vec<usize>>,
}

impl Graph {
    /// Whether candidates `i` and `j` (indices into `candidates`) contradict each other.
    pub fn contradicts(&self, i: usize, j: usize) -> bool {
        self.group_of[i] == self.group_of[j]
            && self.groups[self.group_of[i]].contradicts(self.slot[i], self.slot[j])
    }

    /// The candidates touching part `i`, in increasing order.
    pub fn of_part(&self, i: usize) -> &[usize] {
        self.by_part.get(i).map_or(&[], Vec::as_slice)
    }
}

/// What building candidates needs besides the pair itself.
pub struct BuildContext<'a> {
    pub catalog: &'a Catalog,
    pub scene: &'a Scene,
    pub poses: &'a [Pose],
    pub noise: &'a [PartNoise],
    pub gate_k: f64,
}

/// Build candidates at `poses` with the given per-part noise, gated at `gate_k` sigmas.
pub fn build(
    catalog: &Catalog,
    scene: &Scene,
    poses: &[Pose],
    noise: &[PartNoise],
    gate_k: f64,
    cache: &mut CompatCache,
) -> Graph {
    let ctx = BuildContext {
        catalog,
        scene,
        poses,
        noise,
        gate_k,
    };
    let n = scene.parts.len();
    let world: Vec<WorldFeatures> = (0..n).map(|i| world_of(&ctx, i)).collect();
    let mut g = Graph::default();
    for a in 0..n {
        for b in a + 1..n {
            g.add_pair(&ctx, &world, a, b, cache);
        }
    }
    g
}

fn world_of(ctx: &BuildContext, i: usize) -> WorldFeatures {
    WorldFeatures::new(
        &ctx.catalog.types[ctx.scene.parts[i].type_index],
        &ctx.poses[i],
    )
}

impl Graph {
    /// Add the candidates between part `k` (the scene's last part, just added) and every
    /// part before it.
    pub fn extend(&mut self, ctx: &BuildContext, k: usize, cache: &mut CompatCache) {
        let world: Vec<WorldFeatures> = (0..=k).map(|i| world_of(ctx, i)).collect();
        for a in 0..k {
            self.add_pair(ctx, &world, a, k, cache);
        }
    }

    fn add_pair(
        &mut self,
        ctx: &BuildContext,
        world: &[WorldFeatures],
        a: usize,
        b: usize,
        cache: &mut CompatCache,
    ) {
        let (scene, catalog, noise) = (ctx.scene, ctx.catalog, ctx.noise);
        if scene.parts[a].fixed && scene.parts[b].fixed {
            return;
        }
        let start = self.candidates.len();
        let (wa, wb) = (&world[a], &world[b]);
        let (na, nb) = (GateNoise::of(&noise[a]), GateNoise::of(&noise[b]));
        let bound = errors::angle_gate(&na, &nb, ctx.gate_k);
        let cos_bound = errors::cos_surely_over(bound);
        for kind in [RelationKind::Coplanar, RelationKind::Colinear] {
            for fa in 0..wa.count(kind) {
                for fb in 0..wb.count(kind) {
                    let pair = FeaturePair { kind, fa, fb };
                    if errors::pair_abs_cos(wa, wb, pair) < cos_bound {
                        continue;
                    }
                    if errors::pair_angle(wa, wb, pair) > bound {
                        continue;
                    }
                    if errors::within_offset_gate((wa, &na), (wb, &nb), pair, ctx.gate_k) {
                        self.candidates.push(Candidate { a, b, pair });
                    }
                }
            }
        }
        if self.candidates.len() == start {
            return;
        }
        let members: Vec<usize> = (start..self.candidates.len()).collect();
        let (ta, tb) = (scene.parts[a].type_index, scene.parts[b].type_index);
        let mut edges = Vec::new();
        for i in 0..members.len() {
            for j in i + 1..members.len() {
                let (p1, p2) = (
                    self.candidates[members[i]].pair,
                    self.candidates[members[j]].pair,
                );
                if !cache.compatible(&catalog.types, ta, tb, p1, p2) {
                    edges.push((i, j));
                }
            }
        }
        let cliques = clique_partition(members.len(), &edges);
        let (type_a, type_b) = (&catalog.types[ta], &catalog.types[tb]);
        let (mut exempt_a, mut exempt_b) = (Vec::new(), Vec::new());
        for &m in &members {
            let c = &self.candidates[m];
            if c.pair.kind == RelationKind::Colinear {
                let (sa, sb) = contact::shafts(type_a, c.pair.fa, type_b, c.pair.fb);
                exempt_a.extend(sa);
                exempt_b.extend(sb);
            }
        }
        // Observation noise left in the plane: two and a half deviations of the relative
        // position.
        let margin = 2.5 * (noise[a].cov[(0, 0)] + noise[b].cov[(0, 0)]).sqrt() + 1.0;
        for &m in &members {
            let c = self.candidates[m];
            self.plausible.push(contact::plausible(
                type_a, &world[a], type_b, &world[b], c.pair, &exempt_a, &exempt_b, margin,
            ));
        }
        if self.by_part.len() <= b {
            self.by_part.resize(b + 1, Vec::new());
        }
        self.by_part[a].extend(&members);
        self.by_part[b].extend(&members);
        self.group_of
            .extend(std::iter::repeat_n(self.groups.len(), members.len()));
        self.slot.extend(0..members.len());
        self.groups.push(PairGroup {
            a,
            b,
            members,
            edges,
            cliques,
        });
    }
}

/// Greedy clique partition: take nodes by decreasing degree and put each into the first
/// clique all of whose members it contradicts.
fn clique_partition(n: usize, edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut adj = vec![vec![false; n]; n];
    let mut degree = vec![0usize; n];
    for &(i, j) in edges {
        adj[i][j] = true;
        adj[j][i] = true;
        degree[i] += 1;
        degree[j] += 1;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(degree[i]));
    let mut cliques: Vec<Vec<usize>> = Vec::new();
    for v in order {
        match cliques.iter_mut().find(|c| c.iter().all(|&u| adj[u][v])) {
            Some(c) => c.push(v),
            None => cliques.push(vec![v]),
        }
    }
    cliques
}

impl Candidate {
    pub fn kind(&self) -> RelationKind {
        self.pair.kind
    }
}
