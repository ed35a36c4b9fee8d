//! Development aid: one (task, level, column) cell of the eval tables, trial by trial
//! (usage: debug_eval TASK LEVEL COLUMN, COLUMN one of rdv ag limit).
use teachcell::catalog::parse_catalog;
use teachcell::eval::paper::{evaluate, Column};
use teachcell::eval::{noise::observe, noise::LEVELS, tasks::paper_tasks};
use teachcell::graph::CompatCache;
use teachcell::infer::{Method, Options, Prior};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (ti, li): (usize, usize) = (a[1].parse().unwrap(), a[2].parse().unwrap());
    let col = match a[3].as_str() {
        "rdv" => Column::Method(Method::Rdv),
        "limit" => Column::Limit,
        _ => Column::Method(Method::Ag(Prior::ExactPair)),
    };
    let cat = parse_catalog(
        &std::fs::read_to_string("config/parts.toml").unwrap(),
        "parts",
    )
    .unwrap();
    let tasks = paper_tasks(&cat).unwrap();
    let (st, sr) = LEVELS[li];
    let mut cache = CompatCache::new();
    for k in 0..5u64 {
        let seed = 1000 * ti as u64 + 100 * li as u64 + k;
        let s = observe(&tasks[ti].scene, st, sr, seed);
        let (sc, conv, ms, res) = evaluate(&cat, &s, col, &Options::default(), &mut cache);
        println!("seed {seed}: F {:.3} err_trans {:.3} err_rot {:.4} converged {conv} residual {res:.3e} {ms:.1} ms", sc.f, sc.err_trans, sc.err_rot);
    }
}
