//! teachcell: turns a human's demonstration of an assembly into part poses and the spatial
//! relations between parts (the assembly graph of Wang et al.), as a pure library; the
//! binary in `main.rs` is the thin edge that reads files and maps errors to exit codes.

pub mod arm;
pub mod camsim;
pub mod catalog;
pub mod cell;
pub mod controller;
pub mod convert;
pub mod daemon;
pub mod eval;
pub mod frames;
pub mod geometry;
pub mod graph;
pub mod infer;
pub mod plan;
pub mod rapid;
pub mod report;
pub mod scene;
pub mod sim;
pub mod tomldoc;
pub mod vision;
