//! Evaluation: tasks built from the kit, the noise of formats.md §5, the paper's metrics
//! and tables.

pub mod metrics;
pub mod noise;
pub mod paper;
pub mod tasks;
