//! Development aid: what placing one part of a camsim scenario changes in the settled
//! images, against their noise floor — the per-pixel |ΔR|+|ΔG|+|ΔB| (gain taken out, as
//! the vision front end does) between the means of the last N still frames before and
//! after the placement, on the pixels the noiseless renders say changed and away from them.
//! Usage: change_floor [SCENARIO] [PART (1-based, default 4)] [N (default 12)].
//! The map marks changed pixels by their measured difference: `#` > 30, `+` > 10, `o`
//! below; `!` an unchanged pixel above 10.
use std::path::Path;
use teachcell::camsim::{CamSim, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .cloned()
        .unwrap_or("tests/data/scenarios/t5_washer_trap.toml".into());
    let part: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(4);
    let navg: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(12);
    let sc = Scenario::load(Path::new(&path)).unwrap();
    let (w, h) = (sc.camera.width as usize, sc.camera.height as usize);
    let mut sim = CamSim::new(sc.clone(), false);
    // Noiseless difference.
    let a = sim.static_layer(part - 1).clone();
    let b = sim.static_layer(part).clone();
    let mut n_changed = 0;
    let mut bb = (w, h, 0, 0);
    for i in 0..w * h {
        let d: f32 = (0..3).map(|c| (a.color[i][c] - b.color[i][c]).abs()).sum();
        if d > 0.5 {
            n_changed += 1;
            let (u, v) = (i % w, i / w);
            bb = (bb.0.min(u), bb.1.min(v), bb.2.max(u), bb.3.max(v));
        }
    }
    println!("noiseless: {n_changed} px change, bbox {bb:?}");
    let mut hist = [0usize; 10];
    for i in 0..w * h {
        let d: f32 = (0..3).map(|c| (a.color[i][c] - b.color[i][c]).abs()).sum();
        if d > 0.5 {
            hist[((d / 30.0) as usize).min(9)] += 1;
        }
    }
    println!("noiseless |d| histogram (30-level bins): {hist:?}");
    // Settled means: the last `navg` still frames before placement `part` starts and
    // before the next one starts.
    let mut buf = vec![0u8; sim.payload_len()];
    let t = sc.timing;
    let period = t.approach_ms + t.dwell_ms + t.retreat_ms + t.still_ms;
    let end_of_still = |k: usize| t.lead_in_ms + k as f64 * period; // start of placement k
    let mut sums = [vec![0f64; 3 * w * h], vec![0f64; 3 * w * h]];
    let mut counts = [0usize; 2];
    let mut k = 0u64;
    while sim.has_next() {
        let tm = sim.time_ms(k);
        sim.render_next(&mut buf);
        for (s, edge) in [(0usize, end_of_still(part - 1)), (1, end_of_still(part))] {
            let dt = 1000.0 / sc.fps;
            if tm < edge && tm >= edge - navg as f64 * dt - 1e-6 {
                for (x, y) in sums[s].iter_mut().zip(&buf[..3 * w * h]) {
                    *x += *y as f64;
                }
                counts[s] += 1;
            }
        }
        k += 1;
    }
    println!("frames averaged: {counts:?}");
    let m0: Vec<f64> = sums[0].iter().map(|x| x / counts[0] as f64).collect();
    let m1: Vec<f64> = sums[1].iter().map(|x| x / counts[1] as f64).collect();
    let mut ratios: Vec<f64> = (0..w * h)
        .filter_map(|i| {
            let a: f64 = m0[3 * i..3 * i + 3].iter().sum();
            let b: f64 = m1[3 * i..3 * i + 3].iter().sum();
            (a > 60.0).then(|| b / a)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let gain = ratios[ratios.len() / 2];
    println!("gain {gain:.4}");
    let d: Vec<f64> = (0..w * h)
        .map(|i| {
            (0..3)
                .map(|c| (m1[3 * i + c] - gain * m0[3 * i + c]).abs())
                .sum()
        })
        .collect();
    // Noise floor away from the change.
    let mut far: Vec<f64> = (0..w * h)
        .filter(|&i| {
            let (u, v) = (i % w, i / w);
            u + 20 < bb.0 || u > bb.2 + 20 || v + 20 < bb.1 || v > bb.3 + 20
        })
        .map(|i| d[i])
        .collect();
    far.sort_by(f64::total_cmp);
    let q = |p: f64| far[((far.len() as f64 * p) as usize).min(far.len() - 1)];
    println!(
        "noise floor (|dR|+|dG|+|dB| of settled means, away from the change): median {:.2}, p99 {:.2}, p99.99 {:.2}, max {:.2}",
        q(0.5),
        q(0.99),
        q(0.9999),
        far[far.len() - 1]
    );
    // Changed pixels (truth) and their measured difference.
    let mut dd: Vec<f64> = (0..w * h)
        .filter(|&i| {
            let x: f32 = (0..3).map(|c| (a.color[i][c] - b.color[i][c]).abs()).sum();
            x > 0.5
        })
        .map(|i| d[i])
        .collect();
    dd.sort_by(f64::total_cmp);
    if !dd.is_empty() {
        println!(
            "on the truly changed pixels: min {:.1} median {:.1} max {:.1}; above 30: {}",
            dd[0],
            dd[dd.len() / 2],
            dd[dd.len() - 1],
            dd.iter().filter(|x| **x > 30.0).count()
        );
    }
    // A map of the region.
    if bb.2 > 0 {
        for v in bb.1.saturating_sub(2)..=(bb.3 + 2).min(h - 1) {
            let mut s = String::new();
            for u in bb.0.saturating_sub(2)..=(bb.2 + 2).min(w - 1) {
                let i = v * w + u;
                let x: f32 = (0..3).map(|c| (a.color[i][c] - b.color[i][c]).abs()).sum();
                let ch = if x > 0.5 {
                    if d[i] > 30.0 {
                        '#'
                    } else if d[i] > 10.0 {
                        '+'
                    } else {
                        'o'
                    }
                } else if d[i] > 10.0 {
                    '!'
                } else {
                    '.'
                };
                s.push(ch);
            }
            println!("{s}");
        }
    }
}
