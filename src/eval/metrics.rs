//! The paper's metrics: relation F-measure (eq. 13–14) over unordered relations, and the
//! translational (eq. 15, mm² as written, with its square root) and rotational (eq. 16)
//! pose errors over the non-fixed parts.

use crate::geometry::{rotation_frobenius_error, Pose};
use crate::graph::Candidate;
use crate::scene::Scene;
use std::collections::HashSet;

#[derive(Debug, Clone, Copy, Default)]
pub struct Scores {
    pub f: f64,
    pub precision: f64,
    pub recall: f64,
    pub err_trans: f64,
    pub err_rot: f64,
}

pub fn f_measure(found: &[Candidate], truth: &[Candidate]) -> (f64, f64, f64) {
    let t: HashSet<&Candidate> = truth.iter().collect();
    let f: HashSet<&Candidate> = found.iter().collect();
    let tp = f.intersection(&t).count() as f64;
    let precision = if f.is_empty() {
        1.0
    } else {
        tp / f.len() as f64
    };
    let recall = if t.is_empty() {
        1.0
    } else {
        tp / t.len() as f64
    };
    let fm = if precision + recall == 0.0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    };
    (fm, precision, recall)
}

/// (err_trans mm², err_rot) against the scene's truth poses.
pub fn pose_errors(scene: &Scene, poses: &[Pose]) -> (f64, f64) {
    let (mut et, mut er, mut n) = (0.0, 0.0, 0usize);
    for (p, x) in scene.parts.iter().zip(poses) {
        if p.fixed {
            continue;
        }
        let truth = p.truth.expect("evaluation scenes carry truth");
        et += (truth.translation.vector - x.translation.vector).norm_squared();
        er += rotation_frobenius_error(&x.rotation, &truth.rotation);
        n += 1;
    }
    let n = n.max(1) as f64;
    (et / n, er / n)
}

pub fn score(scene: &Scene, poses: &[Pose], found: &[Candidate], truth: &[Candidate]) -> Scores {
    let (f, precision, recall) = f_measure(found, truth);
    let (err_trans, err_rot) = pose_errors(scene, poses);
    Scores {
        f,
        precision,
        recall,
        err_trans,
        err_rot,
    }
}

pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
