//! The daemon's way from a refined result to a program run on the controller: the planner
//! for the cell, the RAPID emitter, and the controller client. Built from the same cell
//! configuration the daemon reads, so a reload changes all three together.

use std::path::Path;
use std::time::Duration;

use super::config::ControllerSection;
use super::run::{ExecError, ExecEvents, ExecFuture, Program, Programmer};
use crate::arm::Robot;
use crate::catalog::Catalog;
use crate::cell::{parse_cell_noting, CellConfig, CellError};
use crate::controller::{Client, ClientConfig, ModuleText};
use crate::plan::{plan, PlanError, PlanRequest};
use crate::scene::InferenceResult;

pub struct CellProgrammer {
    /// The configuration file, named in what the planner finds missing from it.
    config: std::path::PathBuf,
    cell: CellConfig,
    robot: Robot,
    client: std::sync::Arc<Client>,
}

impl CellProgrammer {
    /// Reads the cell sections of `text` (the file at `path`) and the URDF it names; with
    /// the keys of those sections it ignored, to be warned of.
    pub fn from_config(
        text: &str,
        path: &Path,
        controller: &ControllerSection,
    ) -> Result<(CellProgrammer, Vec<CellError>), String> {
        let (cell, unread) =
            parse_cell_noting(text, &path.display().to_string()).map_err(|e| e.to_string())?;
        let robot = crate::cell::load_robot(&cell, path).map_err(|e| e.to_string())?;
        let secs = Duration::from_secs_f64;
        let client = Client::new(
            controller.address.clone(),
            ClientConfig {
                connect_timeout: secs(controller.connect_timeout_s),
                // One attempt a call: the daemon's own backoff (retry_initial_s..retry_max_s)
                // spaces the retries, so the loop stays responsive while the cell is down.
                attempts: 1,
                ..ClientConfig::default()
            },
        );
        let programmer = CellProgrammer {
            config: path.to_path_buf(),
            cell,
            robot,
            client: std::sync::Arc::new(client),
        };
        Ok((programmer, unread))
    }
}

impl CellProgrammer {
    pub fn cell(&self) -> &CellConfig {
        &self.cell
    }
}

impl Programmer for CellProgrammer {
    fn program(
        &self,
        result: &InferenceResult,
        catalog: &Catalog,
        demo: &str,
    ) -> Result<Program, String> {
        let req = PlanRequest {
            catalog,
            result,
            cell: &self.cell,
            robot: &self.robot,
            name: demo,
        };
        let plan = plan(&req).map_err(|e| match e {
            PlanError::Feeder(m) => format!("plan: {}: {m}", self.config.display()),
            e => format!("plan: {e}"),
        })?;
        let text = crate::rapid::emit(&plan).map_err(|e| format!("RAPID: {e}"))?;
        Ok(Program {
            module: crate::rapid::module_name(&plan),
            entry: crate::rapid::entry_name(&plan),
            text,
            steps: Some(crate::report::live::plan_steps(&plan)),
        })
    }

    fn execute(&self, program: Program, mut events: ExecEvents) -> ExecFuture {
        let client = self.client.clone();
        Box::pin(async move {
            let m = ModuleText {
                module: program.module,
                entry: program.entry,
                text: program.text,
            };
            let module = m.module.clone();
            match client
                .run_module_events(&m, |e| {
                    if let crate::controller::RunEvent::Progress(line) = e {
                        tracing::info!(module = %module, "controller: {line}");
                    }
                    events(e);
                })
                .await
            {
                Ok(out) => Ok(match out.report {
                    Some(r) => r,
                    None => out.done,
                }),
                Err(e) => Err(ExecError {
                    detail: e.to_string(),
                    nothing_ran: e.nothing_ran(),
                }),
            }
        })
    }
}
