//! DROM's driver for FANUC arms over the Remote Motion Interface (RMI, option R912): the
//! CRX-25iA of the paper.
//!
//! The host's timed TCP trajectory is resampled at `rate_hz` (20 Hz by default; the paper
//! executes at 10–30 Hz) and streamed as `FRC_LinearMotion` instructions, each timed
//! (`SpeedType: mSec`) to its share of the trajectory and blended into the next
//! (`CNT 100`), the last before a stop or a gripper switch exact (`FINE`). At most
//! `max_in_flight` instructions are ahead of the arm (the controller buffers 8). The
//! gripper is the controller's digital outputs: each open or close writes the configured
//! `FRC_WriteDOUT`s once the arm is at rest, then waits `settle_s`.
//!
//! A stop (`Driver::stop`, a cancel at a progress report) sends `FRC_Abort`, which ends
//! the motion and discards what is buffered, then `FRC_Initialize` so the next motion can
//! run. An `ErrorID` in any reply, a skipped sequence id, a stall or a dropped connection
//! aborts the motion where the connection allows and comes back as an error naming it;
//! after a dropped connection every call says so until the robot is reopened.
//!
//! ```yaml
//! driver:
//!   plugin: fanuc
//!   config:
//!     address: 192.168.1.100   # the controller (RMI listens on 16001)
//!     utool: 1                 # its tool frame must be robot.yaml's tcp_offset…
//!     tool: [0, 0, 160, 0, 0, 0]   # …which the driver checks at connect (mm, deg)
//!     uframe: 0                # world
//!     gripper:
//!       close: [{port: 1, value: true}, {port: 2, value: false}]
//!       open: [{port: 1, value: false}, {port: 2, value: true}]
//! ```

pub mod frames;
pub mod rmi;

use std::time::{Duration, Instant};

use drom_plugin_sdk::{
    Driver, ExecutionReport, Flow, JointInfo, Open, PluginError, RobotDescription, RobotState,
    TimedTrajectory, export_plugin,
};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::frames::{Xyzwpr, from_xyzwpr, joints_from_fanuc, to_xyzwpr};
use crate::rmi::{Rmi, RmiError};

/// One digital output and the value to write.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// `DO[port]`.
    pub port: u16,
    /// On or off.
    pub value: bool,
}

/// The gripper, driven through digital outputs.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// Written, in order, to close it.
    pub close: Vec<Output>,
    /// Written, in order, to open it.
    pub open: Vec<Output>,
    /// How long the fingers take to move, seconds.
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
}

fn default_settle_s() -> f64 {
    0.5
}

/// The driver's part of `robot.yaml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The robot's id.
    #[serde(default = "default_robot")]
    pub robot: String,
    /// Added by the host; unused.
    #[serde(default)]
    pub robot_folder: Option<String>,
    /// The controller's host name or address.
    pub address: String,
    /// RMI's well-known port.
    #[serde(default = "default_port")]
    pub port: u16,
    /// The tool frame the TCP poses are in.
    #[serde(default = "default_utool")]
    pub utool: u8,
    /// The user frame (0: world, the robot's base).
    #[serde(default)]
    pub uframe: u8,
    /// The tool frame the controller must hold in `utool`, `[x, y, z]` mm and `[w, p, r]`
    /// degrees: checked at connect, so that the controller's TCP is robot.yaml's.
    #[serde(default)]
    pub tool: Option<[f64; 6]>,
    /// The speed override set at connect, percent.
    #[serde(default = "default_override")]
    pub override_percent: u8,
    /// Instructions per trajectory second.
    #[serde(default = "default_rate_hz")]
    pub rate_hz: f64,
    /// Instructions sent ahead of the arm.
    #[serde(default = "default_in_flight")]
    pub max_in_flight: usize,
    /// Whether the controller reports J3 from the horizontal (the J2/J3 interaction).
    #[serde(default = "default_true")]
    pub j23_coupling: bool,
    /// The gripper, if it is wired to the controller's outputs.
    #[serde(default)]
    pub gripper: Option<GripperConfig>,
    /// Seconds any reply may take, beyond a motion's own time.
    #[serde(default = "default_timeout_s")]
    pub timeout_s: f64,
    /// Send `FRC_Reset` at connect (clears the controller's alarms). Off by default:
    /// clearing an alarm is a person's decision.
    #[serde(default)]
    pub reset_on_connect: bool,
}

fn default_robot() -> String {
    "crx25ia".to_string()
}
fn default_port() -> u16 {
    16001
}
fn default_utool() -> u8 {
    1
}
fn default_override() -> u8 {
    100
}
fn default_rate_hz() -> f64 {
    20.0
}
fn default_in_flight() -> usize {
    6
}
fn default_true() -> bool {
    true
}
fn default_timeout_s() -> f64 {
    5.0
}

impl Config {
    /// Parses and checks the config.
    pub fn parse(config: &Value) -> Result<Config, PluginError> {
        let config: Config = serde_json::from_value(config.clone())
            .map_err(|error| PluginError::invalid(format!("config: {error}")))?;
        let check = |ok: bool, what: &str| {
            if ok {
                Ok(())
            } else {
                Err(PluginError::invalid(format!("config: {what}")))
            }
        };
        check(
            (1..=100).contains(&config.override_percent),
            "`override_percent` must be 1–100",
        )?;
        check(
            config.rate_hz.is_finite() && (1.0..=50.0).contains(&config.rate_hz),
            "`rate_hz` must be 1–50 (RMI is not a streaming interface; use Stream Motion above that)",
        )?;
        check(
            (1..=7).contains(&config.max_in_flight),
            "`max_in_flight` must be 1–7 (the controller buffers 8 instructions)",
        )?;
        check(
            config.timeout_s.is_finite() && config.timeout_s > 0.0 && config.timeout_s <= 600.0,
            "`timeout_s` must be in (0, 600]",
        )?;
        if let Some(gripper) = &config.gripper {
            check(
                gripper.settle_s.is_finite() && (0.0..=10.0).contains(&gripper.settle_s),
                "`gripper.settle_s` must be 0–10",
            )?;
            check(
                !gripper.open.is_empty() && !gripper.close.is_empty(),
                "`gripper.open` and `gripper.close` each need at least one output",
            )?;
        }
        Ok(config)
    }
}

/// The CRX-25iA's joints as its URDF gives them (names, ranges, speeds).
fn crx25ia_joints() -> Vec<JointInfo> {
    [
        ("J1", 3.1398473, 1.3962634),
        ("J2", 3.1398473, 1.3962634),
        ("J3", 4.7123890, 2.0943951),
        ("J4", 3.3161256, 1.9634954),
        ("J5", 3.1398473, std::f64::consts::FRAC_PI_2),
        ("J6", 3.9269908, 1.9634954),
    ]
    .into_iter()
    .map(|(name, range, speed)| JointInfo {
        name: name.to_string(),
        lower: -range,
        upper: range,
        max_velocity: speed,
    })
    .collect()
}

/// What the executor sends: a timed linear move, or a gripper switch.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Move {
        /// Trajectory time it ends at.
        t_end: f64,
        /// Its share of the trajectory, ms.
        duration_ms: u64,
        pose: Xyzwpr,
        tcp: [f64; 7],
        /// Stop exactly there (the last move, or one before a gripper switch).
        fine: bool,
    },
    Grip {
        close: bool,
    },
}

/// The trajectory as the instructions that follow it.
fn plan(trajectory: &TimedTrajectory, rate_hz: f64, gripper_closed: bool) -> Vec<Step> {
    let duration = trajectory.duration_s();
    let count = (duration * rate_hz).ceil().max(1.0) as usize;
    let mut steps: Vec<Step> = Vec::with_capacity(count + 2);
    let mut closed = gripper_closed;
    let mut previous_t = 0.0;
    for k in 1..=count {
        let t = (k as f64 / rate_hz).min(duration);
        let sample = trajectory.at(t);
        let mut tcp = [0.0; 7];
        tcp.copy_from_slice(&sample[1..8]);
        let duration_ms = ((t - previous_t) * 1e3).round().max(1.0) as u64;
        previous_t = t;
        steps.push(Step::Move {
            t_end: t,
            duration_ms,
            pose: to_xyzwpr(&tcp),
            tcp,
            fine: k == count,
        });
        let wants_closed = sample[8] > 0.0;
        if wants_closed != closed {
            if let Some(Step::Move { fine, .. }) = steps.last_mut() {
                *fine = true;
            }
            steps.push(Step::Grip {
                close: wants_closed,
            });
            closed = wants_closed;
        }
    }
    steps
}

fn position_json(pose: &Xyzwpr) -> Value {
    let [x, y, z] = pose.xyz_mm;
    let [w, p, r] = pose.wpr_deg;
    json!({"X": x, "Y": y, "Z": z, "W": w, "P": p, "R": r, "Ext1": 0.0, "Ext2": 0.0, "Ext3": 0.0})
}

fn number(value: &Value, key: &str, context: &str) -> Result<f64, PluginError> {
    value
        .get(key)
        .and_then(Value::as_f64)
        .ok_or_else(|| PluginError::failed(format!("{context}: the reply has no `{key}`: {value}")))
}

fn rmi_error(error: RmiError) -> PluginError {
    PluginError::failed(error.to_string())
}

/// The FANUC driver.
pub struct Fanuc {
    config: Config,
    rmi: Rmi,
    gripper_closed: bool,
    opened: Instant,
    /// Nothing is buffered and the arm is still: after connecting, a completed motion or
    /// a halt. A stop then has nothing to do (the host stops after every cancel, which
    /// the driver has already halted).
    at_rest: bool,
}

impl Open for Fanuc {
    fn open(config: &Value) -> Result<Self, PluginError> {
        let config = Config::parse(config)?;
        let rmi = Rmi::connect(
            &config.address,
            config.port,
            Duration::from_secs_f64(config.timeout_s),
        )
        .map_err(|error| {
            PluginError::failed(format!(
                "{error} (is RMI (R912) installed and the controller in AUTO with the teach pendant off?)"
            ))
        })?;
        let mut driver = Fanuc {
            config,
            rmi,
            gripper_closed: false,
            opened: Instant::now(),
            at_rest: true,
        };
        driver.prepare()?;
        Ok(driver)
    }
}

impl Fanuc {
    /// Checks the controller can move, then starts RMI's motion program with this
    /// driver's override and frames.
    fn prepare(&mut self) -> Result<(), PluginError> {
        if self.config.reset_on_connect {
            self.rmi
                .command(json!({"Command": "FRC_Reset"}))
                .map_err(rmi_error)?;
        }
        let status = self
            .rmi
            .command(json!({"Command": "FRC_GetStatus"}))
            .map_err(rmi_error)?;
        if status.get("ServoReady").and_then(Value::as_i64) == Some(0) {
            return Err(PluginError::failed(
                "the controller's servos are off (an emergency stop, an open fence or an alarm): clear it on the teach pendant",
            ));
        }
        if status.get("TPMode").and_then(Value::as_i64) == Some(1) {
            return Err(PluginError::failed(
                "the teach pendant is enabled: RMI moves the arm only with it disabled and the controller in AUTO",
            ));
        }
        self.initialize()?;
        if let Some(expected) = self.config.tool {
            self.check_tool(expected)?;
        }
        Ok(())
    }

    /// `FRC_Initialize` (after connecting or an abort), override and frames.
    fn initialize(&mut self) -> Result<(), PluginError> {
        self.rmi
            .command(json!({"Command": "FRC_Initialize"}))
            .map_err(rmi_error)?;
        self.rmi.restart_sequence();
        self.rmi
            .command(json!({"Command": "FRC_SetOverRide", "Value": self.config.override_percent}))
            .map_err(rmi_error)?;
        self.rmi
            .command(json!({
                "Command": "FRC_SetUFrameUTool",
                "UFrameNumber": self.config.uframe,
                "UToolNumber": self.config.utool,
            }))
            .map_err(rmi_error)?;
        Ok(())
    }

    fn check_tool(&mut self, expected: [f64; 6]) -> Result<(), PluginError> {
        let reply = self
            .rmi
            .command(json!({"Command": "FRC_ReadUToolData", "FrameNumber": self.config.utool}))
            .map_err(rmi_error)?;
        let frame = reply.get("Frame").cloned().unwrap_or(Value::Null);
        let read = |upper: &str| {
            frame
                .get(upper)
                .or_else(|| frame.get(upper.to_lowercase()))
                .and_then(Value::as_f64)
        };
        let held: Option<Vec<f64>> = ["X", "Y", "Z", "W", "P", "R"]
            .iter()
            .map(|key| read(key))
            .collect();
        let Some(held) = held else {
            return Err(PluginError::failed(format!(
                "FRC_ReadUToolData: no tool frame in the reply: {reply}"
            )));
        };
        let off = held
            .iter()
            .zip(expected)
            .any(|(got, want)| (got - want).abs() > 0.5);
        if off {
            return Err(PluginError::failed(format!(
                "the controller's UTool {} is {held:?} (mm, deg) but the driver's `tool` is {expected:?}: the arm would put the TCP elsewhere than robot.yaml's tcp_offset; set one to the other",
                self.config.utool
            )));
        }
        Ok(())
    }

    fn session(&self) -> Result<(), PluginError> {
        match self.rmi.broken() {
            Some(error) => Err(PluginError::failed(format!(
                "the RMI session is gone ({error}); reopen the robot"
            ))),
            None => Ok(()),
        }
    }

    /// Ends any motion and discards what is buffered, then makes RMI ready again.
    fn halt(&mut self) -> Result<(), PluginError> {
        self.session()?;
        self.rmi
            .command(json!({"Command": "FRC_Abort"}))
            .map_err(rmi_error)?;
        self.initialize()?;
        self.at_rest = true;
        Ok(())
    }

    fn read_tcp(&mut self) -> Result<([f64; 7], Value), PluginError> {
        let reply = self
            .rmi
            .command(json!({"Command": "FRC_ReadCartesianPosition"}))
            .map_err(rmi_error)?;
        let position = reply.get("Position").cloned().unwrap_or(Value::Null);
        let context = "FRC_ReadCartesianPosition";
        let pose = Xyzwpr {
            xyz_mm: [
                number(&position, "X", context)?,
                number(&position, "Y", context)?,
                number(&position, "Z", context)?,
            ],
            wpr_deg: [
                number(&position, "W", context)?,
                number(&position, "P", context)?,
                number(&position, "R", context)?,
            ],
        };
        let configuration = reply.get("Configuration").cloned().ok_or_else(|| {
            PluginError::failed(format!("{context}: no `Configuration`: {reply}"))
        })?;
        Ok((from_xyzwpr(&pose), configuration))
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, PluginError> {
        let reply = self
            .rmi
            .command(json!({"Command": "FRC_ReadJointAngles"}))
            .map_err(rmi_error)?;
        let angles = reply.get("JointAngle").cloned().unwrap_or(Value::Null);
        let degrees: Vec<f64> = (1..=6)
            .map(|j| number(&angles, &format!("J{j}"), "FRC_ReadJointAngles"))
            .collect::<Result<_, _>>()?;
        Ok(joints_from_fanuc(&degrees, self.config.j23_coupling))
    }

    fn write_gripper(&mut self, close: bool) -> Result<(), PluginError> {
        let Some(gripper) = self.config.gripper.clone() else {
            // No gripper wired: the command is remembered, nothing moves.
            self.gripper_closed = close;
            return Ok(());
        };
        for output in if close { &gripper.close } else { &gripper.open } {
            self.rmi
                .command(json!({
                    "Command": "FRC_WriteDOUT",
                    "PortNumber": output.port,
                    "PortValue": if output.value { "ON" } else { "OFF" },
                }))
                .map_err(rmi_error)?;
        }
        self.gripper_closed = close;
        Ok(())
    }

    /// Streams the plan; `Err` leaves the arm possibly moving (the caller halts it).
    fn follow(
        &mut self,
        steps: &[Step],
        configuration: &Value,
        run: &mut Run<'_>,
    ) -> Result<(), Interrupted> {
        for step in steps {
            match step {
                Step::Move {
                    t_end,
                    duration_ms,
                    pose,
                    tcp,
                    fine,
                } => {
                    while run.in_flight.len() >= self.config.max_in_flight {
                        run.wait_for_one(self)?;
                    }
                    let mut configuration = configuration.clone();
                    if let Some(numbers) = configuration.as_object_mut() {
                        numbers.insert("UToolNumber".to_string(), json!(self.config.utool));
                        numbers.insert("UFrameNumber".to_string(), json!(self.config.uframe));
                    }
                    let packet = json!({
                        "Instruction": "FRC_LinearMotion",
                        "Configuration": configuration,
                        "Position": position_json(pose),
                        "SpeedType": "mSec",
                        "Speed": duration_ms,
                        "TermType": if *fine { "FINE" } else { "CNT" },
                        "TermValue": if *fine { 0 } else { 100 },
                    });
                    self.rmi
                        .instruction(packet)
                        .map_err(|e| Interrupted::Failed(rmi_error(e)))?;
                    self.at_rest = false;
                    run.in_flight.push_back((*t_end, fine.then_some(*tcp)));
                }
                Step::Grip { close } => {
                    while !run.in_flight.is_empty() {
                        run.wait_for_one(self)?;
                    }
                    self.write_gripper(*close).map_err(Interrupted::Failed)?;
                    let settle = self
                        .config
                        .gripper
                        .as_ref()
                        .map_or(0.0, |gripper| gripper.settle_s);
                    let until = Instant::now() + Duration::from_secs_f64(settle);
                    while Instant::now() < until {
                        run.report()?;
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
            }
        }
        while !run.in_flight.is_empty() {
            run.wait_for_one(self)?;
        }
        (run.progress)(1.0);
        Ok(())
    }
}

/// One motion under way: what is in flight, and the host's progress callback.
struct Run<'a> {
    started: Instant,
    /// Wall seconds per trajectory second (the speed override).
    slowdown: f64,
    duration_s: f64,
    timeout: Duration,
    last_completion: Instant,
    /// Planned end (trajectory time) and, for a `FINE` one, the target of each
    /// instruction in flight.
    in_flight: std::collections::VecDeque<(f64, Option<[f64; 7]>)>,
    progress: &'a mut dyn FnMut(f64) -> Flow,
    /// Distance between a `FINE` target and where the arm stopped, metres.
    max_error_m: f64,
}

impl Run<'_> {
    /// Tells the host how far the motion is; `Err` when it asks to stop.
    fn report(&mut self) -> Result<(), Interrupted> {
        let elapsed = self.started.elapsed().as_secs_f64();
        let fraction = (elapsed / (self.duration_s * self.slowdown).max(1e-9)).clamp(0.0, 1.0);
        if (self.progress)(fraction) == Flow::Cancel {
            return Err(Interrupted::Cancelled(elapsed));
        }
        Ok(())
    }

    /// Waits for the oldest instruction in flight to complete, reporting progress
    /// every 5 ms.
    fn wait_for_one(&mut self, driver: &mut Fanuc) -> Result<(), Interrupted> {
        loop {
            self.report()?;
            match driver.rmi.next_completion(Duration::from_millis(5)) {
                Ok(Some(_)) => {
                    self.last_completion = Instant::now();
                    if let Some((_, Some(target))) = self.in_flight.pop_front() {
                        let (reached, _) = driver.read_tcp().map_err(Interrupted::Failed)?;
                        let error = (0..3)
                            .map(|i| (reached[i] - target[i]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        self.max_error_m = self.max_error_m.max(error);
                    }
                    return Ok(());
                }
                Ok(None) => {
                    let t_end = self.in_flight.front().map_or(0.0, |(t, _)| *t);
                    let expected = Duration::from_secs_f64(
                        (t_end * self.slowdown - self.started.elapsed().as_secs_f64()).max(0.0),
                    );
                    if self.last_completion.elapsed() > expected + self.timeout {
                        return Err(Interrupted::Failed(PluginError::failed(format!(
                            "the controller completed no instruction for {:.1} s: it stalled (look for a HOLD or an alarm on the teach pendant)",
                            self.last_completion.elapsed().as_secs_f64()
                        ))));
                    }
                }
                Err(error) => return Err(Interrupted::Failed(rmi_error(error))),
            }
        }
    }
}

/// Why a motion ended early.
enum Interrupted {
    /// The host asked (after this many seconds).
    Cancelled(f64),
    Failed(PluginError),
}

impl Driver for Fanuc {
    fn describe(&self) -> Result<RobotDescription, PluginError> {
        Ok(RobotDescription {
            robot: self.config.robot.clone(),
            joints: crx25ia_joints(),
            control_rate_hz: self.config.rate_hz,
            simulated: false,
        })
    }

    fn state(&mut self) -> Result<RobotState, PluginError> {
        self.session()?;
        let (tcp, _) = self.read_tcp()?;
        let joints = self.read_joints()?;
        Ok(RobotState {
            tcp,
            gripper: if self.gripper_closed { 1.0 } else { -1.0 },
            joints,
            time_s: self.opened.elapsed().as_secs_f64(),
        })
    }

    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        self.session()?;
        let started = Instant::now();
        let (_, configuration) = self.read_tcp()?;
        let steps = plan(trajectory, self.config.rate_hz, self.gripper_closed);
        let mut run = Run {
            started,
            slowdown: 100.0 / f64::from(self.config.override_percent),
            duration_s: trajectory.duration_s(),
            timeout: Duration::from_secs_f64(self.config.timeout_s),
            last_completion: Instant::now(),
            in_flight: std::collections::VecDeque::new(),
            progress,
            max_error_m: 0.0,
        };
        let followed = self.follow(&steps, &configuration, &mut run);
        let max_error_m = run.max_error_m;
        match followed {
            Ok(()) => {
                self.at_rest = true;
                Ok(ExecutionReport {
                    duration_s: started.elapsed().as_secs_f64(),
                    max_tracking_error_m: max_error_m,
                    end: self.state()?,
                    collisions: Vec::new(),
                })
            }
            Err(Interrupted::Cancelled(after_s)) => {
                self.halt()?;
                Err(PluginError::cancelled(format!(
                    "cancelled at {after_s:.2} s: FRC_Abort sent, the arm is at rest"
                )))
            }
            Err(Interrupted::Failed(error)) => {
                // Stop what the controller still has, when it still listens.
                let halted = match self.halt() {
                    Ok(()) => "the motion was aborted".to_string(),
                    Err(halt) => format!("the motion could not be aborted: {halt}"),
                };
                Err(PluginError::failed(format!("{error}; {halted}")))
            }
        }
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        if self.at_rest {
            return Ok(());
        }
        self.halt()
    }
}

export_plugin!(name: "fanuc", driver: Fanuc);

#[cfg(test)]
mod tests {
    use super::*;

    fn line(duration_s: f64, close_at: Option<f64>) -> TimedTrajectory {
        let samples: Vec<[f64; 9]> = (0..=10)
            .map(|k| {
                let t = duration_s * k as f64 / 10.0;
                let g = if close_at.is_some_and(|at| t >= at) {
                    1.0
                } else {
                    -1.0
                };
                [t, 0.5 + 0.01 * k as f64, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0, g]
            })
            .collect();
        TimedTrajectory::new(samples).unwrap()
    }

    #[test]
    fn a_trajectory_becomes_timed_moves_blended_but_for_the_last() {
        let steps = plan(&line(1.0, None), 20.0, false);
        assert_eq!(steps.len(), 20);
        let total: u64 = steps
            .iter()
            .map(|step| match step {
                Step::Move { duration_ms, .. } => *duration_ms,
                Step::Grip { .. } => 0,
            })
            .sum();
        assert_eq!(total, 1000);
        let fines: Vec<bool> = steps
            .iter()
            .map(|step| matches!(step, Step::Move { fine: true, .. }))
            .collect();
        assert_eq!(fines.iter().filter(|f| **f).count(), 1);
        assert!(fines[19]);
        match &steps[19] {
            Step::Move { pose, .. } => {
                assert!((pose.xyz_mm[0] - 600.0).abs() < 1e-9, "{pose:?}");
                assert!((pose.wpr_deg[0].abs() - 180.0).abs() < 1e-9, "{pose:?}");
            }
            Step::Grip { .. } => unreachable!(),
        }
    }

    #[test]
    fn a_gripper_switch_stops_the_arm_first() {
        let steps = plan(&line(1.0, Some(0.5)), 20.0, false);
        let grip = steps
            .iter()
            .position(|step| matches!(step, Step::Grip { close: true }))
            .unwrap();
        assert!(matches!(steps[grip - 1], Step::Move { fine: true, .. }));
        assert_eq!(
            steps
                .iter()
                .filter(|step| matches!(step, Step::Grip { .. }))
                .count(),
            1
        );
        // Already closed: nothing to switch.
        let steps = plan(&line(1.0, Some(0.0)), 20.0, true);
        assert!(!steps.iter().any(|step| matches!(step, Step::Grip { .. })));
    }

    #[test]
    fn configs_are_checked_and_name_the_field() {
        let error =
            Config::parse(&json!({"address": "10.0.0.1", "override_percent": 0})).unwrap_err();
        assert!(error.message.contains("override_percent"), "{error}");
        let error = Config::parse(&json!({"address": "10.0.0.1", "rate_hz": 200})).unwrap_err();
        assert!(error.message.contains("rate_hz"), "{error}");
        let error = Config::parse(&json!({"adress": "10.0.0.1"})).unwrap_err();
        assert!(error.message.contains("adress"), "{error}");
        let config = Config::parse(&json!({"address": "10.0.0.1"})).unwrap();
        assert_eq!((config.port, config.utool, config.uframe), (16001, 1, 0));
    }
}
