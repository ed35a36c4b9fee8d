//! Observation noise of formats.md §5: t_obs = t + e_t with e_t ~ N(0, σ_t² I) in world
//! axes, R_obs = R·Exp(w) with w ~ N(0, σ_r² I) in part axes; seeded, so a task, level and
//! trial always give the same observations.

use crate::geometry::so3_exp;
use crate::scene::Scene;
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The four noise levels (σ_t mm, σ_r deg).
pub const LEVELS: [(f64, f64); 4] = [(1.0, 1.0), (2.0, 2.0), (3.0, 3.0), (4.0, 4.0)];

/// A copy of `scene` whose non-fixed parts are observed from their truth with noise.
pub fn observe(scene: &Scene, sigma_t: f64, sigma_r_deg: f64, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nt = Normal::new(0.0, sigma_t).expect("finite sigma");
    let nr = Normal::new(0.0, sigma_r_deg.to_radians()).expect("finite sigma");
    let mut out = scene.clone();
    for p in out.parts.iter_mut().filter(|p| !p.fixed) {
        let truth = p.truth.unwrap_or(p.world_from_part);
        let et = Vector3::new(
            nt.sample(&mut rng),
            nt.sample(&mut rng),
            nt.sample(&mut rng),
        );
        let w = Vector3::new(
            nr.sample(&mut rng),
            nr.sample(&mut rng),
            nr.sample(&mut rng),
        );
        p.world_from_part = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + et),
            truth.rotation * so3_exp(&w),
        );
        p.truth = Some(truth);
        p.sigma_t = sigma_t;
        p.sigma_r_deg = sigma_r_deg;
    }
    out
}
