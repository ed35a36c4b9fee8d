//! The continuous side of the assembly graph: which parts are variables, their
//! observations (the factor p(z_i | x_i) of eq. 1) and the relation rows (eq. 2–3) in a
//! form the optimisers share.

use super::sparse::BlockSym;
use crate::catalog::Catalog;
use crate::geometry::{relation_rows_both, right_jacobian_inv, so3_log, Pose, Row};
use crate::graph::Candidate;
use crate::scene::Scene;
use nalgebra::{DVector, Matrix6, Vector6};

/// The scene as an optimisation problem over the non-fixed parts' poses.
pub struct Problem<'a> {
    pub catalog: &'a Catalog,
    pub scene: &'a Scene,
    /// Variable block of each part (None for fixed parts).
    pub var: Vec<Option<usize>>,
    pub nvars: usize,
    /// Observation (or exact pose) of each part.
    pub obs: Vec<Pose>,
    pub sigma_t: Vec<f64>,
    /// Radians.
    pub sigma_r: Vec<f64>,
}

impl<'a> Problem<'a> {
    pub fn new(catalog: &'a Catalog, scene: &'a Scene) -> Self {
        let mut var = Vec::with_capacity(scene.parts.len());
        let mut nvars = 0;
        for p in &scene.parts {
            if p.fixed {
                var.push(None);
            } else {
                var.push(Some(nvars));
                nvars += 1;
            }
        }
        Problem {
            catalog,
            scene,
            var,
            nvars,
            // Files hold quaternions unit to 1e-6 (formats.md §0); the geometry needs them
            // unit to rounding, or every rotated sample is stretched by up to 1e-6.
            obs: scene
                .parts
                .iter()
                .map(|p| {
                    let mut x = p.world_from_part;
                    x.rotation = nalgebra::UnitQuaternion::new_normalize(x.rotation.into_inner());
                    x
                })
                .collect(),
            sigma_t: scene.parts.iter().map(|p| p.sigma_t).collect(),
            sigma_r: scene
                .parts
                .iter()
                .map(|p| p.sigma_r_deg.to_radians())
                .collect(),
        }
    }

    pub fn n(&self) -> usize {
        self.scene.parts.len()
    }

    pub fn type_of(&self, i: usize) -> &crate::catalog::PartType {
        &self.catalog.types[self.scene.parts[i].type_index]
    }

    /// Whitened observation residual of part i and its Jacobian w.r.t. δ_i.
    pub fn obs_residual(&self, i: usize, x: &Pose) -> (Vector6<f64>, Matrix6<f64>) {
        let z = &self.obs[i];
        let dt = (x.translation.vector - z.translation.vector) / self.sigma_t[i];
        let phi = so3_log(&(z.rotation.inverse() * x.rotation));
        let dr = phi / self.sigma_r[i];
        let mut j = Matrix6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .fill_diagonal(1.0 / self.sigma_t[i]);
        j.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(right_jacobian_inv(&phi) / self.sigma_r[i]));
        (Vector6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z), j)
    }

    /// −log p(Z|X) up to a constant, times two.
    pub fn obs_cost(&self, x: &[Pose]) -> f64 {
        (0..self.n())
            .filter(|&i| self.var[i].is_some())
            .map(|i| self.obs_residual(i, &x[i]).0.norm_squared())
            .sum()
    }

    /// Gauss–Newton Hessian and gradient of the observation term.
    pub fn obs_normal_equations(&self, x: &[Pose], h: &mut BlockSym, g: &mut DVector<f64>) {
        for (i, xi) in x.iter().enumerate() {
            if let Some(v) = self.var[i] {
                let (r, j) = self.obs_residual(i, xi);
                let jt = j.transpose();
                h.add(v, v, &(jt * j));
                let mut gb = g.fixed_view_mut::<6, 1>(6 * v, 0);
                gb += jt * r;
            }
        }
    }

    /// Sample rows of both directions of a candidate at poses x.
    pub fn relation_rows(&self, c: &Candidate, x: &[Pose], out: &mut Vec<Row>) {
        relation_rows_both(
            c.pair,
            self.type_of(c.a),
            &x[c.a],
            self.type_of(c.b),
            &x[c.b],
            out,
        );
    }

    /// Apply a step δ (6 per variable) to all poses.
    pub fn retract_all(&self, x: &[Pose], delta: &DVector<f64>) -> Vec<Pose> {
        x.iter()
            .enumerate()
            .map(|(i, p)| match self.var[i] {
                Some(v) => crate::geometry::retract(p, &delta.fixed_rows::<6>(6 * v).into_owned()),
                None => *p,
            })
            .collect()
    }

    pub fn relation_residual(&self, c: &Candidate, x: &[Pose]) -> f64 {
        crate::geometry::relation_residual(
            c.pair,
            self.type_of(c.a),
            &x[c.a],
            self.type_of(c.b),
            &x[c.b],
        )
    }
}

impl Problem<'_> {
    /// The same problem with every part but `k` held fixed at its current value.
    pub fn only_free(&self, k: usize) -> Self {
        let mut mask = vec![false; self.n()];
        mask[k] = true;
        self.restricted(&mask)
    }

    /// The same problem with only the non-fixed parts in `mask` as variables.
    pub fn restricted(&self, mask: &[bool]) -> Self {
        let mut nvars = 0;
        let var = (0..self.n())
            .map(|i| {
                (mask[i] && self.var[i].is_some()).then(|| {
                    nvars += 1;
                    nvars - 1
                })
            })
            .collect();
        Problem {
            catalog: self.catalog,
            scene: self.scene,
            var,
            nvars,
            obs: self.obs.clone(),
            sigma_t: self.sigma_t.clone(),
            sigma_r: self.sigma_r.clone(),
        }
    }
}
