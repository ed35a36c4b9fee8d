//! Block-sparse symmetric systems over the parts' 6-dof pose blocks — the normal equations
//! of the M-step and of the refinement's restoration step — factorised by clarabel's sparse
//! LDLᵀ (QDLDL with an AMD ordering). Parts only couple through chosen relations, so these
//! systems stay sparse where a dense factorisation would cost the cube of the part count.
//! This is also the one place where nalgebra values become clarabel's CSC matrices.

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::QDLDLFactorisation;
use nalgebra::{DVector, Matrix6, RowVector6};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Keys here (block pairs, feature ids) are small integers hashed millions of times per
/// solve: a multiplicative hash instead of SipHash (nothing here sees adversarial keys).
#[derive(Default)]
pub(super) struct IndexHasher(u64);

impl Hasher for IndexHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// A hash map keyed by small integers, with `IndexHasher`.
pub(super) type IndexMap<K, V> = HashMap<K, V, BuildHasherDefault<IndexHasher>>;
type BlockMap = IndexMap<(usize, usize), Matrix6<f64>>;

/// A sparse factorisation kept for the next system of the same block pattern.
#[derive(Default)]
pub struct FactorCache {
    pattern: Vec<(usize, usize)>,
    factor: Option<QDLDLFactorisation<f64>>,
}

/// Up to this many blocks a dense Cholesky is cheaper than ordering and sparse LDLᵀ.
const DENSE_BLOCKS: usize = 16;

/// A symmetric matrix of `n` × `n` blocks of 6 × 6, only the upper blocks stored.
#[derive(Debug, Clone, Default)]
pub struct BlockSym {
    pub n: usize,
    blocks: BlockMap,
}

impl BlockSym {
    pub fn new(n: usize) -> Self {
        BlockSym {
            n,
            blocks: BlockMap::default(),
        }
    }

    /// Add `m` to block (i, j) (and so its transpose to (j, i)).
    pub fn add(&mut self, i: usize, j: usize, m: &Matrix6<f64>) {
        if i <= j {
            *self.blocks.entry((i, j)).or_insert_with(Matrix6::zeros) += m;
        } else {
            *self.blocks.entry((j, i)).or_insert_with(Matrix6::zeros) += m.transpose();
        }
    }

    /// Add the Gauss–Newton contribution w·Jᵀ J of one residual row touching blocks a and
    /// b (either may be absent).
    pub fn add_row(
        &mut self,
        a: Option<usize>,
        ja: &RowVector6<f64>,
        b: Option<usize>,
        jb: &RowVector6<f64>,
        w: f64,
    ) {
        if let Some(a) = a {
            self.add(a, a, &(w * ja.transpose() * ja));
        }
        if let Some(b) = b {
            self.add(b, b, &(w * jb.transpose() * jb));
        }
        if let (Some(a), Some(b)) = (a, b) {
            self.add(a, b, &(w * ja.transpose() * jb));
        }
    }

    /// `add_row` for each of `rows`, all touching blocks a and b (one relation's rows):
    /// the three blocks are looked up once, not once per row. Each block sums its rows'
    /// terms in the same order as `add_row` would, so the sums are the same to the bit.
    pub fn add_rows<'r>(
        &mut self,
        a: Option<usize>,
        b: Option<usize>,
        rows: impl IntoIterator<Item = (&'r RowVector6<f64>, &'r RowVector6<f64>)>,
        w: f64,
    ) {
        let mut rows = rows.into_iter().peekable();
        let (Some(a), Some(b)) = (a, b) else {
            for (ja, jb) in rows {
                self.add_row(a, ja, b, jb, w);
            }
            return;
        };
        // No row, no block: one made here would change the sparsity pattern. A part
        // against itself (no relation is) is left to `add_row` too.
        if a == b || rows.peek().is_none() {
            for (ja, jb) in rows {
                self.add_row(Some(a), ja, Some(b), jb, w);
            }
            return;
        }
        let off = (a.min(b), a.max(b));
        for key in [(a, a), (b, b), off] {
            self.blocks.entry(key).or_insert_with(Matrix6::zeros);
        }
        let [Some(aa), Some(bb), Some(ab)] = self.blocks.get_disjoint_mut([&(a, a), &(b, b), &off])
        else {
            unreachable!("the three blocks were just made");
        };
        for (ja, jb) in rows {
            *aa += w * ja.transpose() * ja;
            *bb += w * jb.transpose() * jb;
            let m = w * ja.transpose() * jb;
            if a <= b {
                *ab += m;
            } else {
                *ab += m.transpose();
            }
        }
    }

    fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; 6 * self.n];
        for (&(i, j), m) in &self.blocks {
            if i == j {
                for k in 0..6 {
                    d[6 * i + k] = m[(k, k)];
                }
            }
        }
        d
    }

    /// Upper triangle as CSC, with `extra[k]` added to diagonal entry k (only where the
    /// diagonal block is present). Built column by column in order, so
    /// no triplet sort is needed.
    pub fn to_csc_upper(&self, extra: &[f64]) -> CscMatrix<f64> {
        let mut keys: Vec<(usize, usize)> = self.blocks.keys().copied().collect();
        keys.sort_unstable_by_key(|&(i, j)| (j, i));
        let n = 6 * self.n;
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(36 * keys.len());
        let mut nzval = Vec::with_capacity(36 * keys.len());
        colptr.push(0);
        let mut start = 0;
        for bj in 0..self.n {
            let mut end = start;
            while end < keys.len() && keys[end].1 == bj {
                end += 1;
            }
            for c in 0..6 {
                let col = 6 * bj + c;
                for &(bi, _) in &keys[start..end] {
                    let m = &self.blocks[&(bi, bj)];
                    let rmax = if bi == bj { c } else { 5 };
                    for r in 0..=rmax {
                        let mut v = m[(r, c)];
                        if bi == bj && r == c {
                            v += extra.get(col).copied().unwrap_or(0.0);
                        }
                        rowval.push(6 * bi + r);
                        nzval.push(v);
                    }
                }
                colptr.push(rowval.len());
            }
            start = end;
        }
        CscMatrix::new(n, n, colptr, rowval, nzval)
    }

    /// Solve (A + λ·(diag(A) + 1) + μ·I) x = b, A positive semidefinite; None when the
    /// factorisation fails.
    #[cfg(test)]
    pub fn solve_damped(&self, b: &DVector<f64>, lambda: f64, mu: f64) -> Option<DVector<f64>> {
        self.solve_damped_cached(b, lambda, mu, &mut FactorCache::default())
    }

    /// `solve_damped` reusing `cache`'s ordering and symbolic analysis when this system
    /// has the sparsity pattern of the one it last factorised (an M-step's iterations and
    /// damping retries all do), and keeping this one's for the next.
    pub fn solve_damped_cached(
        &self,
        b: &DVector<f64>,
        lambda: f64,
        mu: f64,
        cache: &mut FactorCache,
    ) -> Option<DVector<f64>> {
        let mut x = [b.clone()];
        self.solve_damped_many(&mut x, lambda, mu, cache)?;
        let [x] = x;
        Some(x)
    }

    /// `solve_damped_cached` for several right-hand sides with one factorisation, each
    /// solved in place; None when the factorisation fails or a solution is not finite.
    pub fn solve_damped_many(
        &self,
        bs: &mut [DVector<f64>],
        lambda: f64,
        mu: f64,
        cache: &mut FactorCache,
    ) -> Option<()> {
        let extra: Vec<f64> = self
            .diagonal()
            .iter()
            .map(|d| lambda * (1.0 + d) + mu)
            .collect();
        if self.n <= DENSE_BLOCKS {
            self.solve_dense(bs, &extra)?;
        } else {
            // A block no row touches still needs its diagonal for the damping to land on.
            let mut full = self.clone();
            for k in 0..self.n {
                full.blocks.entry((k, k)).or_insert_with(Matrix6::zeros);
            }
            let a = full.to_csc_upper(&extra);
            let mut pattern: Vec<(usize, usize)> = full.blocks.keys().copied().collect();
            pattern.sort_unstable();
            // The same pattern gives the same ordering and analysis, so refactoring the
            // new values gives what a fresh factorisation would.
            let f = match &mut cache.factor {
                Some(f) if cache.pattern == pattern => {
                    let all: Vec<usize> = (0..a.nzval.len()).collect();
                    f.update_values(&all, &a.nzval);
                    if f.refactor().is_err() {
                        cache.factor = None;
                        return None;
                    }
                    f
                }
                _ => {
                    cache.factor = None;
                    cache.pattern = pattern;
                    cache.factor.insert(QDLDLFactorisation::new(&a, None).ok()?)
                }
            };
            for b in bs.iter_mut() {
                f.solve(b.as_mut_slice());
            }
        }
        bs.iter()
            .all(|x| x.iter().all(|v| v.is_finite()))
            .then_some(())
    }

    fn solve_dense(&self, bs: &mut [DVector<f64>], extra: &[f64]) -> Option<()> {
        let n = 6 * self.n;
        let mut a = nalgebra::DMatrix::zeros(n, n);
        for (&(i, j), m) in &self.blocks {
            a.view_mut((6 * i, 6 * j), (6, 6)).copy_from(m);
            if i != j {
                a.view_mut((6 * j, 6 * i), (6, 6)).copy_from(&m.transpose());
            }
        }
        for (k, e) in extra.iter().enumerate() {
            a[(k, k)] += e;
        }
        let chol = a.cholesky()?;
        for b in bs.iter_mut() {
            chol.solve_mut(b);
        }
        Some(())
    }

    /// Largest diagonal entry (a scale for regularisation).
    pub fn max_diagonal(&self) -> f64 {
        self.diagonal().into_iter().fold(0.0, f64::max)
    }
}

/// CSC matrix from (row, column, value) triplets; repeated entries are summed, explicit
/// zeros kept. A counting sort by column: clarabel's own constructor sorts the triplets,
/// a tenth of a 9-part refinement.
pub fn csc_from_triplets(m: usize, n: usize, trip: &[(usize, usize, f64)]) -> CscMatrix<f64> {
    let mut colptr = vec![0usize; n + 1];
    for t in trip {
        colptr[t.1 + 1] += 1;
    }
    for j in 0..n {
        colptr[j + 1] += colptr[j];
    }
    let mut next = colptr.clone();
    let mut entries = vec![(0usize, 0.0); trip.len()];
    for &(r, c, v) in trip {
        entries[next[c]] = (r, v);
        next[c] += 1;
    }
    let (mut rowval, mut nzval) = (
        Vec::with_capacity(trip.len()),
        Vec::with_capacity(trip.len()),
    );
    let mut out_ptr = vec![0usize; n + 1];
    for j in 0..n {
        let col = &mut entries[colptr[j]..colptr[j + 1]];
        if !col.is_sorted_by_key(|e| e.0) {
            col.sort_by_key(|e| e.0);
        }
        for &(r, v) in col.iter() {
            if rowval.len() > out_ptr[j] && rowval.last() == Some(&r) {
                *nzval.last_mut().expect("a value per row") += v;
            } else {
                rowval.push(r);
                nzval.push(v);
            }
        }
        out_ptr[j + 1] = rowval.len();
    }
    CscMatrix::new(m, n, out_ptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(nblocks: usize) {
        let mut a = BlockSym::new(nblocks);
        let m0 = Matrix6::from_fn(|i, j| {
            if i == j {
                4.0 + i as f64
            } else {
                0.3 / (1.0 + (i + j) as f64)
            }
        });
        let c = Matrix6::from_fn(|i, j| 0.1 * (i as f64 - j as f64 + 0.5));
        for k in 0..nblocks {
            a.add(k, k, &(m0 * (1.0 + k as f64 / 7.0)));
            if k + 2 < nblocks {
                a.add(k + 2, k, &c);
            }
        }
        let b = DVector::from_fn(6 * nblocks, |i, _| (i as f64).sin());
        let x = a.solve_damped(&b, 0.1, 1e-9).unwrap();
        let mut dense = nalgebra::DMatrix::zeros(6 * nblocks, 6 * nblocks);
        for (&(i, j), m) in &a.blocks {
            dense.view_mut((6 * i, 6 * j), (6, 6)).copy_from(m);
            if i != j {
                dense
                    .view_mut((6 * j, 6 * i), (6, 6))
                    .copy_from(&m.transpose());
            }
        }
        for k in 0..6 * nblocks {
            dense[(k, k)] += 0.1 * (1.0 + dense[(k, k)]) + 1e-9;
        }
        assert!((dense * &x - &b).norm() < 1e-9, "{nblocks} blocks");
    }

    #[test]
    fn triplets_become_the_csc_clarabel_builds() {
        // Out of order, a repeated entry and an explicit zero.
        let trip = [
            (2, 1, 1.5),
            (0, 1, -2.0),
            (1, 0, 0.0),
            (2, 1, 0.25),
            (0, 3, 4.0),
            (3, 0, 1.0),
        ];
        let ours = csc_from_triplets(4, 4, &trip);
        let theirs = CscMatrix::new_from_triplets(
            4,
            4,
            trip.iter().map(|t| t.0).collect(),
            trip.iter().map(|t| t.1).collect(),
            trip.iter().map(|t| t.2).collect(),
        );
        assert_eq!(ours.colptr, theirs.colptr);
        assert_eq!(ours.rowval, theirs.rowval);
        assert_eq!(ours.nzval, theirs.nzval);
        assert_eq!(ours.nzval, vec![0.0, 1.0, -2.0, 1.75, 4.0]);
    }

    #[test]
    fn dense_and_sparse_paths_solve_the_damped_system() {
        check(3);
        check(DENSE_BLOCKS + 9);
    }

    /// One relation's rows added at once give the blocks, bit for bit, that adding them
    /// row by row gives: either part first, either part fixed, rows on top of blocks
    /// already there, and no block where there is no row.
    #[test]
    fn rows_added_at_once_sum_as_row_by_row() {
        let row = |k: usize| RowVector6::from_fn(|_, j| ((7 * k + 3 * j) as f64 * 0.37).sin());
        let rows: Vec<(RowVector6<f64>, RowVector6<f64>)> =
            (0..9).map(|k| (row(k), row(k + 20) * 3.1)).collect();
        for (a, b) in [
            (Some(1), Some(3)),
            (Some(3), Some(1)),
            (None, Some(2)),
            (Some(2), None),
        ] {
            let (mut each, mut once) = (BlockSym::new(4), BlockSym::new(4));
            for h in [&mut each, &mut once] {
                h.add(1, 3, &Matrix6::from_fn(|i, j| (i * 6 + j) as f64 / 7.0));
                h.add(2, 2, &Matrix6::identity());
            }
            for (ja, jb) in &rows {
                each.add_row(a, ja, b, jb, 0.3);
            }
            once.add_rows(a, b, rows.iter().map(|(ja, jb)| (ja, jb)), 0.3);
            once.add_rows(Some(0), Some(2), std::iter::empty(), 0.3);
            let sorted = |h: &BlockSym| {
                let mut v: Vec<_> = h.blocks.iter().map(|(k, m)| (*k, *m)).collect();
                v.sort_by_key(|e| e.0);
                v
            };
            assert_eq!(sorted(&each), sorted(&once), "{a:?} {b:?}");
        }
    }

    #[test]
    fn a_block_no_row_touches_is_held_by_the_damping() {
        for n in [3, DENSE_BLOCKS + 4] {
            let mut a = BlockSym::new(n);
            for k in 1..n {
                a.add(k, k, &Matrix6::identity());
            }
            let b = DVector::from_element(6 * n, 1.0);
            let x = a
                .solve_damped(&b, 0.0, 1e-3)
                .expect("regularised system solves");
            assert!(
                (x[0] - 1e3).abs() < 1e-6 && (x[6 * n - 1] - 1.0 / (1.0 + 1e-3)).abs() < 1e-9,
                "{n}"
            );
        }
    }
}
