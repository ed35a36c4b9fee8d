//! The `Machine` the interpreter drives: MoveJ, MoveL and MoveAbsJ as checked motions of
//! the simulated arm (MoveL in small steps along the line, configuration changes refused),
//! the gripper's output and input, WaitDI, WaitTime and TPWrite.

use super::motion::conf_matches;
use super::{
    err, pose_of, World, CONFIG_JUMP_DEG, EV_CONFIG, EV_JOINT_LIMIT, EV_OUT_OF_REACH,
    EV_WAIT_FOREVER, EV_WAIT_MAXTIME, STEP_DEG, STEP_MM,
};
use crate::geometry::Pose;
use crate::rapid::interp::{CartesianMove, JointMove};
use crate::rapid::{Machine, MachineError, Pos};
use nalgebra::{Translation3, UnitQuaternion, Vector3};

impl Machine for World {
    fn move_j(&mut self, m: &CartesianMove) -> Result<(), MachineError> {
        Self::check_tool(m.tool.robhold)?;
        let tool0_from_tcp = pose_of(&m.tool.tframe);
        self.tool = tool0_from_tcp;
        let target = Self::base_from_tcp(m);
        let to = self.solve(&target, &tool0_from_tcp, m.conf_check.then_some(m.to.conf))?;
        let end = self.cell.collider.world_from_base * target;
        self.update_exemptions(&end);
        // TCP speed bounds the time as well as the axes do.
        let here = self.robot().fk(&self.joints) * tool0_from_tcp;
        let dist = (target.translation.vector - here.translation.vector).norm();
        let ang = (here.rotation.inverse() * target.rotation)
            .angle()
            .to_degrees();
        let min_t = m
            .time_s
            .unwrap_or((dist / m.speed.v_tcp).max(ang / m.speed.v_ori.max(1e-9)));
        self.joint_motion(to, min_t)
    }

    fn move_l(&mut self, m: &CartesianMove) -> Result<(), MachineError> {
        Self::check_tool(m.tool.robhold)?;
        let tool0_from_tcp = pose_of(&m.tool.tframe);
        self.tool = tool0_from_tcp;
        let target = Self::base_from_tcp(m);
        let end = self.cell.collider.world_from_base * target;
        self.update_exemptions(&end);
        let start = self.robot().fk(&self.joints) * tool0_from_tcp;
        let d: Vector3<f64> = target.translation.vector - start.translation.vector;
        let ang = (start.rotation.inverse() * target.rotation)
            .angle()
            .to_degrees();
        let n = ((d.norm() / STEP_MM).max(ang / STEP_DEG).ceil() as usize).max(1);
        let dur = m
            .time_s
            .unwrap_or((d.norm() / m.speed.v_tcp).max(ang / m.speed.v_ori.max(1e-9)));
        let t0 = self.time_s;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let rot: UnitQuaternion<f64> = start.rotation.slerp(&target.rotation, s);
            let p = Pose::from_parts(Translation3::from(start.translation.vector + s * d), rot);
            let q =
                match self.solve(&p, &tool0_from_tcp, None) {
                    Ok(q) => q,
                    Err(e) if e.errno == EV_OUT_OF_REACH => {
                        // Out of reach along the way: at a limit or beyond the arm.
                        let near_limit =
                            self.robot().limits_deg().iter().zip(&self.joints).position(
                                |((lo, hi), q)| (q - lo).abs() < 1.0 || (hi - q).abs() < 1.0,
                            );
                        return Err(match near_limit {
                            Some(axis) => err(
                                EV_JOINT_LIMIT,
                                format!("joint {} at its limit on a linear path", axis + 1),
                            ),
                            None => e,
                        });
                    }
                    Err(e) => return Err(e),
                };
            let jump = q
                .iter()
                .zip(&self.joints)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if m.conf_check && jump > CONFIG_JUMP_DEG {
                return Err(err(
                    EV_CONFIG,
                    format!("configuration change on a linear path ({jump:.1}° in one step)"),
                ));
            }
            self.visit(q, t0 + s * dur)?;
        }
        if m.conf_check {
            let end_conf = self.robot().confdata(&self.joints);
            if !conf_matches(&self.joints, end_conf, m.to.conf) {
                return Err(err(
                    EV_CONFIG,
                    format!(
                        "linear motion ends in configuration {end_conf:?}, programmed {:?}",
                        m.to.conf
                    ),
                ));
            }
        }
        self.advance(dur);
        Ok(())
    }

    fn move_abs_j(&mut self, m: &JointMove) -> Result<(), MachineError> {
        Self::check_tool(m.tool.robhold)?;
        self.tool = pose_of(&m.tool.tframe);
        if let Some(axis) = self.robot().first_joint_outside(&m.to_deg) {
            return Err(err(
                EV_JOINT_LIMIT,
                format!(
                    "joint {} target {:.3}° outside its limits {:?}",
                    axis + 1,
                    m.to_deg[axis],
                    self.robot().limits_deg()[axis]
                ),
            ));
        }
        let end = self.world_from_tcp(&m.to_deg, &self.tool.clone());
        self.update_exemptions(&end);
        self.joint_motion(m.to_deg, m.time_s.unwrap_or(0.0))
    }

    fn set_do(&mut self, signal: &str, value: f64) -> Result<(), MachineError> {
        if !signal.eq_ignore_ascii_case(&self.cell.close_output) {
            self.messages.push(format!("{signal} := {value}"));
            return Ok(());
        }
        let close = value != 0.0;
        if close == self.closed {
            return Ok(());
        }
        self.closed = close;
        if close {
            self.attach_at_feeder();
        } else {
            self.release();
        }
        // The fingers move while the program goes on; WaitDI waits for them.
        let joints = self.joints;
        let t = self.time_s;
        self.visit(joints, t)
    }

    fn read_signal(&mut self, signal: &str) -> Result<f64, MachineError> {
        if signal.eq_ignore_ascii_case(&self.cell.closed_input) {
            Ok(if self.held.is_some() { 1.0 } else { 0.0 })
        } else if signal.eq_ignore_ascii_case(&self.cell.close_output) {
            Ok(if self.closed { 1.0 } else { 0.0 })
        } else {
            Ok(0.0)
        }
    }

    fn wait_di(&mut self, signal: &str, value: f64, max: Option<f64>) -> Result<(), MachineError> {
        let now = self.read_signal(signal)?;
        if now == value {
            let dt = if signal.eq_ignore_ascii_case(&self.cell.closed_input) {
                self.cell.gripper_time_s
            } else {
                0.0
            };
            self.advance(dt);
            return Ok(());
        }
        // Nothing in the cell changes an input while the program waits.
        match max {
            Some(t) => {
                self.advance(t);
                Err(err(
                    EV_WAIT_MAXTIME,
                    format!("{signal} did not become {value} within {t} s"),
                ))
            }
            None => Err(err(
                EV_WAIT_FOREVER,
                format!("{signal} can never become {value}: the program would wait forever"),
            )),
        }
    }

    fn wait_time(&mut self, s: f64) -> Result<(), MachineError> {
        self.advance(s);
        Ok(())
    }

    fn tp_write(&mut self, text: &str) {
        self.messages.push(text.to_string());
    }

    fn at(&mut self, _pos: Pos, _instruction: &str) {}
}
