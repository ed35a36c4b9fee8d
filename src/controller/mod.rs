//! Talking to a controller: the wire protocol (`protocol`, one definition for the client
//! and every server), framed reads and writes with deadlines (`io`), and the tokio client
//! (`client`). The RAPID end is programs/TeachServer.mod; the virtual one is `sim`.

pub mod client;
pub mod io;
pub mod protocol;

pub use client::{
    Client, ClientConfig, ClientError, ModuleText, Phase, RunEvent, RunOutcome, Status,
};
