//! The always-on teach station (`teachcell run`): configuration, the journal that makes
//! every change durable, the station's state machine, the control socket, systemd's notify
//! protocol, and the main loop that turns signals, socket commands, frames and timers into
//! one stream of events.

pub mod camera;
pub mod config;
pub mod control;
pub mod journal;
mod live;
pub mod notify;
mod programmer;
mod run;
mod sending;
pub mod station;

pub use programmer::CellProgrammer;
pub use run::{run, DaemonError, ExecError, ExecEvents, ExecFuture, Program, Programmer};
