//! What the development aids among the examples share: which kit they run on.

use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::tasks::{kit2_tasks, paper_tasks, Task};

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
