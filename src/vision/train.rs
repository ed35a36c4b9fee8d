//! Training data for the colour classifier: each catalogue type rendered by camsim's ray
//! caster on its own, resting on one of its faces at random places, turns, light and
//! noise; the features are taken from exactly the pixels the part covers.

use super::classify::{features, Classifier, FEATURES};
use super::pose::part_shape;
use crate::camsim::{cast_static, Primitive, Rays, Shading};
use crate::catalog::Catalog;
use crate::frames::CameraModel;
use crate::geometry::Pose;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// `per_type` rendered samples of every type of the catalogue.
pub fn training_samples(
    catalog: &Catalog,
    camera: &CameraModel,
    per_type: usize,
    seed: u64,
) -> Vec<(usize, [f64; FEATURES])> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rays = Rays::new(camera);
    let mut out = Vec::new();
    for (t, ty) in catalog.types.iter().enumerate() {
        let rests = part_shape(ty).rests;
        for j in 0..per_type {
            // Mostly the natural face down, sometimes another.
            let rest = if j % 4 == 3 {
                &rests[rng.random_range(0..rests.len())]
            } else {
                &rests[0]
            };
            let yaw = rng.random_range(0.0..std::f64::consts::TAU);
            let support = [0.0, 8.0, 30.0, 60.0][rng.random_range(0..4)];
            let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            let pose = Pose::from_parts(
                Translation3::new(
                    rng.random_range(-110.0..110.0),
                    rng.random_range(-110.0..110.0),
                    support - rest.seat_z,
                ),
                rz * rest.rotation,
            );
            let light = Vector3::new(
                0.3 + rng.random_range(-0.15..0.15),
                -0.25 + rng.random_range(-0.15..0.15),
                1.0,
            )
            .normalize();
            let shading = Shading {
                light,
                ambient: rng.random_range(0.28..0.42),
            };
            let prims = Primitive::of_part(ty, &pose, 0);
            let layer = cast_static(camera, &rays, &shading, -10.0, [70, 72, 78], &prims);
            let gain = rng.random_range(0.9..1.1) as f32;
            let sigma = rng.random_range(0.3..2.5);
            let noise = Normal::new(0.0, sigma).expect("finite sigma");
            let pixels: Vec<[f32; 3]> = layer
                .part
                .iter()
                .zip(&layer.color)
                .filter(|(p, _)| **p == 0)
                .map(|(_, c)| {
                    c.map(|x| (x * gain + noise.sample(&mut rng) as f32).clamp(0.0, 255.0))
                })
                .collect();
            if pixels.len() >= 20 {
                out.push((t, features(pixels.into_iter())));
            }
        }
    }
    out
}

/// Trains the classifier on every type of the catalogue.
pub fn train(catalog: &Catalog, camera: &CameraModel, per_type: usize, seed: u64) -> Classifier {
    let samples = training_samples(catalog, camera, per_type, seed);
    Classifier::train(
        catalog.types.iter().map(|t| t.name.clone()).collect(),
        &samples,
    )
}
