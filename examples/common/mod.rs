//! What the development aids among the examples share: which kit they run on, the
//! evaluation's trials in its order and with its seeds, a candidate's name. Each example
//! compiles its own copy and uses some of it.
#![allow(dead_code)]

use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::noise::{observe, LEVELS};
use teachcell::eval::tasks::{kit2_tasks, paper_tasks, Task};
use teachcell::graph::Candidate;
use teachcell::infer::Problem;
use teachcell::scene::Scene;

/// The first kit's catalogue and `eval paper`'s tasks, or with `KIT2` set the second
/// kit's and `eval kit2`'s.
pub fn kit() -> (Catalog, Vec<Task>) {
    let kit2 = std::env::var("KIT2").is_ok();
    let file = if kit2 {
        "tests/data/kit2.toml"
    } else {
        "config/parts.toml"
    };
    let cat = parse_catalog(&std::fs::read_to_string(file).unwrap(), file).unwrap();
    let tasks = if kit2 {
        kit2_tasks(&cat).unwrap()
    } else {
        paper_tasks(&cat).unwrap()
    };
    (cat, tasks)
}

/// One of `eval`'s trials: a task at noise level `li` (0 to 3, N1 to N4), observed with
/// the seed `eval` gives it.
pub struct Trial<'a> {
    pub task: &'a Task,
    pub li: usize,
    pub seed: u64,
    pub scene: Scene,
}

/// `eval`'s five trials per task and level, in its order; only level `lv` when given.
pub fn trials(tasks: &[Task], lv: Option<usize>) -> impl Iterator<Item = Trial<'_>> {
    tasks.iter().enumerate().flat_map(move |(ti, task)| {
        LEVELS
            .iter()
            .enumerate()
            .filter(move |&(li, _)| lv.is_none_or(|l| l == li))
            .flat_map(move |(li, &(st, sr))| {
                (0..5u64).map(move |k| {
                    let seed = 1000 * ti as u64 + 100 * li as u64 + k;
                    Trial {
                        task,
                        li,
                        seed,
                        scene: observe(&task.scene, st, sr, seed),
                    }
                })
            })
    })
}

/// A candidate as `kind a.feature ~ b.feature`, with the parts' ids.
pub fn candidate_name(p: &Problem, s: &Scene, c: &Candidate) -> String {
    let (ta, tb) = (p.type_of(c.a), p.type_of(c.b));
    let (fa, fb) = match c.kind() {
        teachcell::geometry::RelationKind::Coplanar => {
            (&ta.planes[c.pair.fa].name, &tb.planes[c.pair.fb].name)
        }
        _ => (&ta.axes[c.pair.fa].name, &tb.axes[c.pair.fb].name),
    };
    format!(
        "{} {}.{} ~ {}.{}",
        c.kind().as_str(),
        s.parts[c.a].id,
        fa,
        s.parts[c.b].id,
        fb
    )
}
