//! `teachcell eval paper`: the paper's Tables I–III on our eight tasks. Each (task, level,
//! method) runs five seeded trials; F is their mean, the pose errors their median
//! (formats.md §5). Beside RDV and AG stand the paper's clique prior, the independent
//! prior of eq. 6, and the limit — eq. 10 solved with the true relations.

use super::metrics::{median, score, Scores};
use super::noise::{observe, LEVELS};
use super::tasks::Task;
use crate::catalog::Catalog;
use crate::graph::{Candidate, CompatCache};
use crate::infer::{exact_relations, refine, run, spanning, Method, Options, Prior, Problem};
use crate::scene::Scene;
use std::fmt::Write;
use std::time::Instant;

pub const TRIALS: u64 = 5;

/// The columns of the tables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Column {
    Method(Method),
    /// The paper's AG as published: clique prior, no contact prior.
    AgPaper,
    Limit,
}

impl Column {
    pub fn label(self) -> &'static str {
        match self {
            Column::Method(Method::Rdv) => "RDV",
            Column::Method(Method::Ag(Prior::ExactPair)) => "AG",
            Column::Method(Method::Ag(Prior::Cliques)) => "AG-cl",
            Column::Method(Method::Ag(Prior::Independent)) => "IND",
            Column::AgPaper => "AG-pp",
            Column::Limit => "LIMIT",
        }
    }
}

pub const COLUMNS: [Column; 6] = [
    Column::Method(Method::Rdv),
    Column::Method(Method::Ag(Prior::ExactPair)),
    Column::Method(Method::Ag(Prior::Cliques)),
    Column::AgPaper,
    Column::Method(Method::Ag(Prior::Independent)),
    Column::Limit,
];

/// One cell: a (task, level, column) over the trials.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cell {
    pub f: f64,
    pub err_trans: f64,
    pub err_rot: f64,
    /// Trials whose result was flagged not converged.
    pub not_converged: usize,
    /// Median solve time, ms.
    pub time_ms: f64,
}

pub struct Report {
    pub tasks: Vec<String>,
    /// cells[task][level][column]
    pub cells: Vec<Vec<Vec<Cell>>>,
    /// True relations missed by the candidate gate, and all true relations, summed.
    pub gate_missed: [usize; 4],
    pub truth_total: [usize; 4],
    pub max_reported_residual: f64,
}

pub fn truth_relations(p: &Problem, scene: &Scene) -> Vec<Candidate> {
    let truth: Vec<_> = scene
        .parts
        .iter()
        .map(|q| q.truth.unwrap_or(q.world_from_part))
        .collect();
    exact_relations(p, &truth)
}

/// Evaluate one observed scene with one column.
pub fn evaluate(
    catalog: &Catalog,
    scene: &Scene,
    column: Column,
    opts: &Options,
    cache: &mut CompatCache,
) -> (Scores, bool, f64, f64) {
    let p = Problem::new(catalog, scene);
    let truth = truth_relations(&p, scene);
    let start = Instant::now();
    let (poses, found, converged, residual) = match column {
        Column::Method(m) => {
            let o = run(&p, m, opts, cache);
            (o.poses, o.relations, o.converged, o.max_relation_residual)
        }
        Column::AgPaper => {
            let paper = Options {
                contact_prior: false,
                solids: false,
                offset_spread: false,
                ..opts.clone()
            };
            let o = run(&p, Method::Ag(Prior::Cliques), &paper, cache);
            (o.poses, o.relations, o.converged, o.max_relation_residual)
        }
        Column::Limit => {
            let r = refine(&p, &p.obs, &spanning(&p, &truth), opts.max_sqp_iterations);
            (r.poses, truth.clone(), r.converged, r.max_residual)
        }
    };
    let ms = start.elapsed().as_secs_f64() * 1e3;
    (
        score(scene, &poses, &found, &truth),
        converged,
        ms,
        residual,
    )
}

pub fn run_paper(catalog: &Catalog, tasks: &[Task], columns: &[Column], opts: &Options) -> Report {
    let mut cache = CompatCache::new();
    let mut cells = Vec::new();
    let mut gate_missed = [0; 4];
    let mut truth_total = [0; 4];
    let mut max_reported_residual: f64 = 0.0;
    for (ti, task) in tasks.iter().enumerate() {
        let mut per_level = Vec::new();
        for (li, &(st, sr)) in LEVELS.iter().enumerate() {
            let scenes: Vec<Scene> = (0..TRIALS)
                .map(|k| observe(&task.scene, st, sr, 1000 * ti as u64 + 100 * li as u64 + k))
                .collect();
            for s in &scenes {
                let p = Problem::new(catalog, s);
                let truth = truth_relations(&p, s);
                let noise: Vec<_> = (0..p.n())
                    .map(|i| {
                        if s.parts[i].fixed {
                            crate::graph::errors::PartNoise::fixed()
                        } else {
                            crate::graph::errors::PartNoise::observed(st, sr)
                        }
                    })
                    .collect();
                let g = crate::graph::build(catalog, s, &p.obs, &noise, opts.gate_k, &mut cache);
                let kept: std::collections::HashSet<_> = g.candidates.iter().collect();
                gate_missed[li] += truth.iter().filter(|c| !kept.contains(c)).count();
                truth_total[li] += truth.len();
            }
            let mut row = Vec::new();
            for &col in columns {
                let mut fs = Vec::new();
                let (mut et, mut er, mut ms) = (Vec::new(), Vec::new(), Vec::new());
                let mut nc = 0;
                for s in &scenes {
                    let (sc, conv, t, res) = evaluate(catalog, s, col, opts, &mut cache);
                    if col != Column::Method(Method::Rdv) && conv {
                        max_reported_residual = max_reported_residual.max(res);
                    }
                    fs.push(sc.f);
                    et.push(sc.err_trans);
                    er.push(sc.err_rot);
                    ms.push(t);
                    nc += usize::from(!conv);
                }
                row.push(Cell {
                    f: fs.iter().sum::<f64>() / fs.len() as f64,
                    err_trans: median(&mut et),
                    err_rot: median(&mut er),
                    not_converged: nc,
                    time_ms: median(&mut ms),
                });
            }
            per_level.push(row);
        }
        cells.push(per_level);
    }
    Report {
        tasks: tasks.iter().map(|t| t.name.clone()).collect(),
        cells,
        gate_missed,
        truth_total,
        max_reported_residual,
    }
}

fn table(
    out: &mut String,
    title: &str,
    r: &Report,
    columns: &[Column],
    value: &dyn Fn(&Cell) -> f64,
    digits: usize,
) {
    let w = 7;
    let _ = writeln!(out, "{title}");
    let _ = write!(out, "{:<18}", "Noise");
    for l in 0..LEVELS.len() {
        let _ = write!(
            out,
            "{:<width$}",
            format!("N{}", l + 1),
            width = w * columns.len() + 2
        );
    }
    let _ = writeln!(out);
    let _ = write!(out, "{:<18}", "Method");
    for _ in 0..LEVELS.len() {
        for c in columns {
            let _ = write!(out, "{:>w$}", c.label());
        }
        let _ = write!(out, "  ");
    }
    let _ = writeln!(out);
    let mut sums = vec![vec![0.0; columns.len()]; LEVELS.len()];
    for (ti, name) in r.tasks.iter().enumerate() {
        let _ = write!(out, "{:<18}", name);
        for (l, level_sums) in sums.iter_mut().enumerate() {
            for (ci, sum) in level_sums.iter_mut().enumerate() {
                let v = value(&r.cells[ti][l][ci]);
                *sum += v;
                let _ = write!(out, "{:>w$.digits$}", v);
            }
            let _ = write!(out, "  ");
        }
        let _ = writeln!(out);
    }
    let _ = write!(out, "{:<18}", "Mean");
    for s in &sums {
        for v in s {
            let _ = write!(out, "{:>w$.digits$}", v / r.tasks.len() as f64);
        }
        let _ = write!(out, "  ");
    }
    let _ = writeln!(out);
    let _ = writeln!(out);
}

pub fn format_report(r: &Report, columns: &[Column]) -> String {
    let mut out = String::new();
    let f_cols: Vec<Column> = columns
        .iter()
        .copied()
        .filter(|c| *c != Column::Limit)
        .collect();
    let f_idx: Vec<usize> = f_cols
        .iter()
        .map(|c| columns.iter().position(|x| x == c).unwrap())
        .collect();
    let sub = Report {
        tasks: r.tasks.clone(),
        cells: r
            .cells
            .iter()
            .map(|lv| {
                lv.iter()
                    .map(|row| f_idx.iter().map(|&i| row[i]).collect())
                    .collect()
            })
            .collect(),
        gate_missed: r.gate_missed,
        truth_total: r.truth_total,
        max_reported_residual: r.max_reported_residual,
    };
    table(
        &mut out,
        "TABLE I. Relation F-measure (mean of 5 trials)",
        &sub,
        &f_cols,
        &|c| c.f,
        2,
    );
    table(
        &mut out,
        "TABLE II. Translational error err_trans, mm^2 as eq. 15 is written (median of 5)",
        r,
        columns,
        &|c| c.err_trans,
        2,
    );
    table(
        &mut out,
        "TABLE IIb. sqrt(err_trans), mm",
        r,
        columns,
        &|c| c.err_trans.sqrt(),
        2,
    );
    table(
        &mut out,
        "TABLE III. Rotational error err_rot, eq. 16 (median of 5)",
        r,
        columns,
        &|c| c.err_rot,
        3,
    );
    table(
        &mut out,
        "Trials flagged converged: false (of 5)",
        r,
        columns,
        &|c| c.not_converged as f64,
        0,
    );
    table(
        &mut out,
        "Median solve time, ms",
        r,
        columns,
        &|c| c.time_ms,
        2,
    );
    let _ = writeln!(
        out,
        "Gate (k sigmas at the observations): true relations missed per level:"
    );
    for l in 0..LEVELS.len() {
        let _ = writeln!(
            out,
            "  N{}: {} of {}",
            l + 1,
            r.gate_missed[l],
            r.truth_total[l]
        );
    }
    let _ = writeln!(
        out,
        "Largest residual of a reported relation in a converged AG/IND/LIMIT result: {:.3e} mm",
        r.max_reported_residual
    );
    out
}
