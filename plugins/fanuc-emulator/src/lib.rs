//! A FANUC controller's Remote Motion Interface on loopback: what DROM's FANUC driver is
//! tested against, and what an integrator can point a `robot.yaml` at before the real
//! arm is on the network.
//!
//! It speaks RMI as FANUC's manual B-84184EN describes it: `\r\n`-terminated JSON over
//! TCP; `FRC_Connect` on the well-known port answers a session port; commands are
//! answered at once, instructions when the arm has finished them, with `ErrorID` in every
//! reply. It keeps a joint state (the robot's URDF chain gives the TCP), runs at most 8
//! buffered instructions one after the other at their commanded speed (`mmSec`, `mSec`,
//! `Time`) scaled by the override, checks consecutive sequence ids, and records every
//! packet and every digital output written.
//!
//! Faults for tests ([`Fault`]): a reply with an `ErrorID`, a dropped connection, a
//! controller that stops answering, a completion with a skipped sequence id, servos off,
//! the teach pendant enabled.
//!
//! What it does not model: blending (`CNT` moves end exactly at their targets), the
//! controller's own speed and acceleration limits, singularities other than an
//! unreachable target (answered `invalid destination position`).

use std::collections::VecDeque;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use drom_core::Pose;
use drom_core::robot::RobotSpec;
use drom_host::kinematics::Chain;
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Map, Value, json};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{TcpListener, TcpStream};

/// RMI's error codes the emulator answers with (B-84184EN).
pub mod codes {
    /// The servos are off.
    pub const SERVO_OFF: u64 = 2_556_935;
    /// An instruction before `FRC_Initialize`, or after `FRC_Abort`.
    pub const RMI_NOT_RUNNING: u64 = 2_556_937;
    /// A command the controller does not know.
    pub const INVALID_COMMAND: u64 = 2_556_941;
    /// An instruction the controller does not know.
    pub const INVALID_INSTRUCTION: u64 = 2_556_948;
    /// A value out of range.
    pub const INVALID_VALUE: u64 = 2_556_949;
    /// The speed override is not 1–100.
    pub const INVALID_OVERRIDE: u64 = 2_556_933;
    /// The UTool number is not 1–10.
    pub const INVALID_UTOOL: u64 = 2_556_930;
    /// The UFrame number is not 0–9.
    pub const INVALID_UFRAME: u64 = 2_556_931;
    /// The buffer holds 8 instructions already.
    pub const WAIT_FOR_INSTRUCTION_DONE: u64 = 2_556_956;
    /// A sequence id that is not the next one.
    pub const INVALID_SEQUENCE_ID: u64 = 2_556_957;
    /// A speed type other than `mmSec`, `InchMin`, `Time`, `mSec`.
    pub const INVALID_SPEED_TYPE: u64 = 2_556_958;
    /// A speed of 0 or less.
    pub const INVALID_SPEED: u64 = 2_556_959;
    /// A term type other than `FINE`, `CNT`, `CR`.
    pub const INVALID_TERM_TYPE: u64 = 2_556_960;
    /// A term value out of 0–100.
    pub const INVALID_TERM_VALUE: u64 = 2_556_961;
    /// A target the arm cannot reach.
    pub const INVALID_DESTINATION: u64 = 2_556_964;
    /// A port number of 0.
    pub const INVALID_PORT: u64 = 2_556_966;
}

/// How many instructions the controller buffers.
pub const BUFFER: usize = 8;

/// A fault to inject.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The next packet named `packet` (`FRC_LinearMotion`, `FRC_Initialize`) is answered
    /// with `code`; an instruction so answered stops the arm and empties the buffer.
    ErrorOn {
        /// The packet's name.
        packet: String,
        /// The `ErrorID`.
        code: u64,
    },
    /// The session's connection is closed after this many more completed instructions.
    DropAfter(usize),
    /// After this many more completed instructions the controller stops moving and never
    /// answers again (a hung controller).
    StallAfter(usize),
    /// The next completion carries the sequence id after its own (one looks skipped).
    SkipSequence,
}

/// An instruction in the buffer.
#[derive(Debug, Clone)]
struct Motion {
    name: String,
    sequence: u64,
    target: Target,
    /// Seconds at 100 % override, or the TCP speed in m/s.
    timing: Timing,
    /// Progress 0..1, and where it started, once it runs.
    running: Option<(f64, Vec<f64>, Pose)>,
}

#[derive(Debug, Clone)]
enum Target {
    /// A TCP pose reached in a straight line.
    Linear(Pose),
    /// Joints (URDF, rad) reached joint-interpolated.
    Joints(Vec<f64>),
    /// A wait.
    Wait,
}

#[derive(Debug, Clone, Copy)]
enum Timing {
    Seconds(f64),
    MetresPerSecond(f64),
}

/// The controller's state, shared with the test.
struct Controller {
    chain: Chain,
    joints: Vec<f64>,
    j23_coupling: bool,
    tool: [f64; 6],
    servo_ready: bool,
    tp_enabled: bool,
    initialized: bool,
    paused: bool,
    next_sequence: u64,
    override_percent: f64,
    utool: u64,
    uframe: u64,
    buffer: VecDeque<Motion>,
    faults: VecDeque<Fault>,
    stalled: bool,
    drop_now: bool,
    packets: Vec<Value>,
    outputs: Vec<(u64, bool)>,
    completed: u64,
    time_tag: u64,
}

/// A running emulator; it stops when dropped.
pub struct Emulator {
    address: SocketAddr,
    controller: Arc<Mutex<Controller>>,
    runtime: Option<tokio::runtime::Runtime>,
}

/// What to emulate.
#[derive(Debug, Clone)]
pub struct Options {
    /// Where to listen for `FRC_Connect`; port 0 picks a free one.
    pub listen: SocketAddr,
    /// Whether J3 is reported from the horizontal (FANUC's default).
    pub j23_coupling: bool,
    /// UTool 1's frame, `[x, y, z]` mm and `[w, p, r]` degrees.
    pub tool: [f64; 6],
}

impl Options {
    /// Loopback, a free port, J2/J3 interaction on, the tool at robot.yaml's `tcp_offset`.
    pub fn for_robot(spec: &RobotSpec) -> Options {
        let tool = spec.kinematics.as_ref().map_or([0.0; 6], |k| {
            let (r, p, y) = k.tcp_offset.orientation.euler_angles();
            [
                k.tcp_offset.position.x * 1e3,
                k.tcp_offset.position.y * 1e3,
                k.tcp_offset.position.z * 1e3,
                r.to_degrees(),
                p.to_degrees(),
                y.to_degrees(),
            ]
        });
        Options {
            listen: SocketAddr::new(IpAddr::from([127, 0, 0, 1]), 0),
            j23_coupling: true,
            tool,
        }
    }
}

fn wpr_to_pose(position: &Value) -> Option<Pose> {
    let get = |key: &str| position.get(key).and_then(Value::as_f64);
    let (x, y, z) = (get("X")?, get("Y")?, get("Z")?);
    let (w, p, r) = (get("W")?, get("P")?, get("R")?);
    Some(Pose {
        position: Vector3::new(x, y, z) * 1e-3,
        // nalgebra's (roll, pitch, yaw) is Rz(yaw)·Ry(pitch)·Rx(roll): FANUC's W, P, R.
        orientation: UnitQuaternion::from_euler_angles(
            w.to_radians(),
            p.to_radians(),
            r.to_radians(),
        ),
    })
}

fn pose_to_wpr(pose: &Pose) -> Value {
    let (w, p, r) = pose.orientation.euler_angles();
    json!({
        "X": pose.position.x * 1e3, "Y": pose.position.y * 1e3, "Z": pose.position.z * 1e3,
        "W": w.to_degrees(), "P": p.to_degrees(), "R": r.to_degrees(),
        "Ext1": 0.0, "Ext2": 0.0, "Ext3": 0.0,
    })
}

impl Controller {
    fn tcp(&self) -> Pose {
        self.chain.forward(&self.joints)
    }

    fn fanuc_joints(&self) -> Vec<f64> {
        let mut degrees: Vec<f64> = self.joints.iter().map(|j| j.to_degrees()).collect();
        if self.j23_coupling && degrees.len() >= 3 {
            degrees[2] -= degrees[1];
        }
        degrees
    }

    fn urdf_joints(&self, fanuc_deg: &[f64]) -> Vec<f64> {
        let mut joints: Vec<f64> = fanuc_deg.iter().map(|d| d.to_radians()).collect();
        if self.j23_coupling && joints.len() >= 3 {
            joints[2] += joints[1];
        }
        joints
    }

    /// A fault for `packet`, taken from the queue.
    fn error_for(&mut self, packet: &str) -> Option<u64> {
        let at = self
            .faults
            .iter()
            .position(|f| matches!(f, Fault::ErrorOn { packet: p, .. } if p == packet))?;
        match self.faults.remove(at) {
            Some(Fault::ErrorOn { code, .. }) => Some(code),
            _ => None,
        }
    }

    fn command(&mut self, name: &str, packet: &Value) -> Value {
        let mut reply = Map::new();
        reply.insert("Command".to_string(), json!(name));
        if let Some(code) = self.error_for(name) {
            reply.insert("ErrorID".to_string(), json!(code));
            return Value::Object(reply);
        }
        let field = |key: &str| packet.get(key).and_then(Value::as_u64);
        let code = match name {
            "FRC_Initialize" => {
                if self.servo_ready && !self.tp_enabled {
                    self.initialized = true;
                    self.paused = false;
                    self.next_sequence = 1;
                    self.buffer.clear();
                    reply.insert("GroupMask".to_string(), json!(1));
                    0
                } else {
                    codes::SERVO_OFF
                }
            }
            "FRC_Abort" => {
                self.buffer.clear();
                self.initialized = false;
                0
            }
            "FRC_Pause" => {
                self.paused = true;
                0
            }
            "FRC_Continue" => {
                self.paused = false;
                0
            }
            "FRC_Reset" => 0,
            "FRC_GetStatus" => {
                reply.insert("ServoReady".to_string(), json!(i32::from(self.servo_ready)));
                reply.insert("TPMode".to_string(), json!(i32::from(self.tp_enabled)));
                reply.insert(
                    "RMIMotionStatus".to_string(),
                    json!(i32::from(!self.buffer.is_empty())),
                );
                reply.insert(
                    "ProgramStatus".to_string(),
                    json!(i32::from(self.initialized)),
                );
                reply.insert("SingleStepMode".to_string(), json!(0));
                reply.insert("NumberUTool".to_string(), json!(10));
                reply.insert("NumberUFrame".to_string(), json!(9));
                0
            }
            "FRC_SetOverRide" => match field("Value") {
                Some(value @ 1..=100) => {
                    self.override_percent = value as f64;
                    0
                }
                _ => codes::INVALID_OVERRIDE,
            },
            "FRC_SetUFrameUTool" => match (field("UFrameNumber"), field("UToolNumber")) {
                (Some(frame @ 0..=9), Some(tool @ 1..=10)) => {
                    self.uframe = frame;
                    self.utool = tool;
                    0
                }
                (Some(0..=9), _) => codes::INVALID_UTOOL,
                _ => codes::INVALID_UFRAME,
            },
            "FRC_ReadUToolData" => match field("FrameNumber") {
                Some(number @ 1..=10) => {
                    let tool = if number == 1 { self.tool } else { [0.0; 6] };
                    reply.insert("UToolNumber".to_string(), json!(number));
                    reply.insert(
                        "Frame".to_string(),
                        json!({"X": tool[0], "Y": tool[1], "Z": tool[2], "W": tool[3], "P": tool[4], "R": tool[5]}),
                    );
                    0
                }
                _ => codes::INVALID_UTOOL,
            },
            "FRC_ReadCartesianPosition" => {
                self.time_tag += 1;
                reply.insert("TimeTag".to_string(), json!(self.time_tag));
                reply.insert(
                    "Configuration".to_string(),
                    json!({"UToolNumber": self.utool, "UFrameNumber": self.uframe,
                           "Front": 1, "Up": 1, "Left": 0, "Flip": 0, "Turn4": 0, "Turn5": 0, "Turn6": 0}),
                );
                reply.insert("Position".to_string(), pose_to_wpr(&self.tcp()));
                reply.insert("Group".to_string(), json!(1));
                0
            }
            "FRC_ReadJointAngles" => {
                self.time_tag += 1;
                let degrees = self.fanuc_joints();
                let mut angles = Map::new();
                for j in 0..9 {
                    angles.insert(
                        format!("J{}", j + 1),
                        json!(degrees.get(j).copied().unwrap_or(0.0)),
                    );
                }
                reply.insert("TimeTag".to_string(), json!(self.time_tag));
                reply.insert("JointAngle".to_string(), Value::Object(angles));
                reply.insert("Group".to_string(), json!(1));
                0
            }
            "FRC_WriteDOUT" => {
                let on = packet.get("PortValue").and_then(Value::as_str);
                match (field("PortNumber"), on) {
                    (Some(port), Some(value @ ("ON" | "OFF"))) if port > 0 => {
                        self.outputs.push((port, value == "ON"));
                        0
                    }
                    (Some(0), _) => codes::INVALID_PORT,
                    _ => codes::INVALID_VALUE,
                }
            }
            _ => codes::INVALID_COMMAND,
        };
        reply.insert("ErrorID".to_string(), json!(code));
        Value::Object(reply)
    }

    /// Checks and buffers an instruction; a reply now when it is refused.
    fn instruction(&mut self, name: &str, packet: &Value) -> Option<Value> {
        let sequence = packet
            .get("SequenceID")
            .and_then(Value::as_u64)
            .unwrap_or(0);
        let refuse =
            |code: u64| Some(json!({"Instruction": name, "ErrorID": code, "SequenceID": sequence}));
        if let Some(code) = self.error_for(name) {
            self.buffer.clear();
            self.initialized = false;
            return refuse(code);
        }
        if !self.initialized {
            return refuse(codes::RMI_NOT_RUNNING);
        }
        if sequence != self.next_sequence {
            return refuse(codes::INVALID_SEQUENCE_ID);
        }
        if self.buffer.len() >= BUFFER {
            return refuse(codes::WAIT_FOR_INSTRUCTION_DONE);
        }
        let target = match name {
            "FRC_LinearMotion" | "FRC_JointMotion" => {
                let Some(pose) = packet.get("Position").and_then(wpr_to_pose) else {
                    return refuse(codes::INVALID_VALUE);
                };
                if name == "FRC_LinearMotion" {
                    Target::Linear(pose)
                } else {
                    match self.chain.inverse(&pose, &self.joints) {
                        Ok(joints) => Target::Joints(joints),
                        Err(_) => return refuse(codes::INVALID_DESTINATION),
                    }
                }
            }
            "FRC_JointMotionJRep" => {
                let angles = packet.get("JointAngle");
                let degrees: Option<Vec<f64>> = (1..=self.joints.len())
                    .map(|j| {
                        angles
                            .and_then(|a| a.get(format!("J{j}")))
                            .and_then(Value::as_f64)
                    })
                    .collect();
                match degrees {
                    Some(degrees) => Target::Joints(self.urdf_joints(&degrees)),
                    None => return refuse(codes::INVALID_VALUE),
                }
            }
            "FRC_WaitTime" => Target::Wait,
            _ => return refuse(codes::INVALID_INSTRUCTION),
        };
        let timing = if name == "FRC_WaitTime" {
            match packet.get("Time").and_then(Value::as_f64) {
                Some(seconds) if seconds >= 0.0 => Timing::Seconds(seconds),
                _ => return refuse(codes::INVALID_VALUE),
            }
        } else {
            let speed = packet.get("Speed").and_then(Value::as_f64).unwrap_or(0.0);
            if speed <= 0.0 {
                return refuse(codes::INVALID_SPEED);
            }
            match packet.get("TermType").and_then(Value::as_str) {
                Some("FINE" | "CNT" | "CR") => {}
                _ => return refuse(codes::INVALID_TERM_TYPE),
            }
            if packet
                .get("TermValue")
                .and_then(Value::as_u64)
                .is_none_or(|v| v > 100)
            {
                return refuse(codes::INVALID_TERM_VALUE);
            }
            match packet.get("SpeedType").and_then(Value::as_str) {
                Some("mSec") => Timing::Seconds(speed * 1e-3),
                Some("Time") => Timing::Seconds(speed * 0.1),
                Some("mmSec") => Timing::MetresPerSecond(speed * 1e-3),
                Some("InchMin") => Timing::MetresPerSecond(speed * 0.0254 / 60.0),
                _ => return refuse(codes::INVALID_SPEED_TYPE),
            }
        };
        self.next_sequence += 1;
        self.buffer.push_back(Motion {
            name: name.to_string(),
            sequence,
            target,
            timing,
            running: None,
        });
        None
    }

    /// Moves the arm `dt` seconds on; the completions this produced.
    fn advance(&mut self, mut dt: f64) -> Vec<Value> {
        let mut done = Vec::new();
        while dt > 1e-12 && !self.paused && !self.stalled {
            let joints = self.joints.clone();
            let start_pose = self.tcp();
            let Some(motion) = self.buffer.front_mut() else {
                break;
            };
            let (progress, from_joints, from_pose) = motion
                .running
                .get_or_insert((0.0, joints, start_pose))
                .clone();
            let seconds = match (motion.timing, &motion.target) {
                (Timing::Seconds(s), _) => s,
                (Timing::MetresPerSecond(v), Target::Linear(pose)) => {
                    (pose.position - from_pose.position).norm() / v
                }
                (Timing::MetresPerSecond(v), Target::Joints(joints)) => {
                    (self.chain.forward(joints).position - from_pose.position).norm() / v
                }
                (Timing::MetresPerSecond(_), Target::Wait) => 0.0,
            } / (self.override_percent / 100.0);
            let remaining = (1.0 - progress) * seconds;
            let reached = if remaining <= dt {
                dt -= remaining;
                1.0
            } else {
                let reached = progress + dt / seconds;
                dt = 0.0;
                reached
            };
            let target = motion.target.clone();
            let name = motion.name.clone();
            let sequence = motion.sequence;
            if let Some(running) = motion.running.as_mut() {
                running.0 = reached;
            }
            match target {
                Target::Linear(goal) => {
                    let position = from_pose.position.lerp(&goal.position, reached);
                    let orientation = from_pose
                        .orientation
                        .try_slerp(&goal.orientation, reached, 1e-9)
                        .unwrap_or(goal.orientation);
                    let pose = Pose {
                        position,
                        orientation,
                    };
                    match self.chain.inverse(&pose, &self.joints) {
                        Ok(joints) => self.joints = joints,
                        Err(_) => {
                            // The straight line leaves the workspace: stop there.
                            self.buffer.clear();
                            self.initialized = false;
                            done.push(json!({"Instruction": name, "ErrorID": codes::INVALID_DESTINATION, "SequenceID": sequence}));
                            break;
                        }
                    }
                }
                Target::Joints(goal) => {
                    self.joints = from_joints
                        .iter()
                        .zip(&goal)
                        .map(|(a, b)| a + (b - a) * reached)
                        .collect();
                }
                Target::Wait => {}
            }
            if reached >= 1.0 {
                self.buffer.pop_front();
                self.completed += 1;
                let mut reported = sequence;
                if let Some(at) = self.faults.iter().position(|f| *f == Fault::SkipSequence) {
                    self.faults.remove(at);
                    reported += 1;
                }
                done.push(json!({"Instruction": name, "ErrorID": 0, "SequenceID": reported}));
                for fault in self.faults.iter_mut() {
                    match fault {
                        Fault::DropAfter(n) | Fault::StallAfter(n) => *n = n.saturating_sub(1),
                        _ => {}
                    }
                }
                let due: Vec<Fault> = self
                    .faults
                    .iter()
                    .filter(|f| matches!(f, Fault::DropAfter(0) | Fault::StallAfter(0)))
                    .cloned()
                    .collect();
                self.faults
                    .retain(|f| !matches!(f, Fault::DropAfter(0) | Fault::StallAfter(0)));
                for fault in due {
                    match fault {
                        Fault::DropAfter(_) => self.drop_now = true,
                        Fault::StallAfter(_) => self.stalled = true,
                        _ => {}
                    }
                }
                if self.drop_now || self.stalled {
                    break;
                }
            }
        }
        done
    }
}

fn lock(controller: &Mutex<Controller>) -> MutexGuard<'_, Controller> {
    controller
        .lock()
        .unwrap_or_else(|poison| poison.into_inner())
}

async fn write_line(
    stream: &mut (impl AsyncWriteExt + Unpin),
    reply: &Value,
) -> std::io::Result<()> {
    let mut bytes = reply.to_string().into_bytes();
    bytes.extend_from_slice(b"\r\n");
    stream.write_all(&bytes).await
}

/// The well-known port: answers `FRC_Connect` with a session port, then serves it.
async fn serve(listener: TcpListener, controller: Arc<Mutex<Controller>>) {
    loop {
        let Ok((stream, _)) = listener.accept().await else {
            return;
        };
        let controller = Arc::clone(&controller);
        tokio::spawn(async move {
            let _ = stream.set_nodelay(true);
            let mut connection = BufReader::new(stream);
            let mut line = String::new();
            if connection.read_line(&mut line).await.unwrap_or(0) == 0 {
                return;
            }
            let packet: Value = serde_json::from_str(line.trim()).unwrap_or(Value::Null);
            lock(&controller).packets.push(packet.clone());
            let stream = connection.get_mut();
            if packet.get("Communication").and_then(Value::as_str) != Some("FRC_Connect") {
                let refused =
                    json!({"Communication": "FRC_Connect", "ErrorID": codes::INVALID_COMMAND});
                let _ = write_line(stream, &refused).await;
                return;
            }
            let ip = stream
                .local_addr()
                .map(|a| a.ip())
                .unwrap_or(IpAddr::from([127, 0, 0, 1]));
            let Ok(session) = TcpListener::bind(SocketAddr::new(ip, 0)).await else {
                return;
            };
            let port = session.local_addr().map(|a| a.port()).unwrap_or(0);
            let reply = json!({"Communication": "FRC_Connect", "ErrorID": 0, "PortNumber": port,
                               "MajorVersion": 7, "MinorVersion": 7});
            if write_line(stream, &reply).await.is_err() {
                return;
            }
            drop(connection);
            if let Ok(Ok((stream, _))) =
                tokio::time::timeout(Duration::from_secs(10), session.accept()).await
            {
                let _ = stream.set_nodelay(true);
                run_session(stream, controller).await;
            }
        });
    }
}

/// One RMI session: packets in, replies and completions out, the arm moving meanwhile.
async fn run_session(stream: TcpStream, controller: Arc<Mutex<Controller>>) {
    let (reader, mut writer) = stream.into_split();
    let mut lines = BufReader::new(reader).lines();
    let tick = Duration::from_millis(4);
    let mut clock = tokio::time::interval(tick);
    clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last = tokio::time::Instant::now();
    loop {
        tokio::select! {
            line = lines.next_line() => {
                let Ok(Some(line)) = line else { return };
                let (replies, disconnect) = {
                    let mut c = lock(&controller);
                    if c.stalled {
                        continue;
                    }
                    let packet: Value = match serde_json::from_str(&line) {
                        Ok(packet) => packet,
                        Err(_) => {
                            c.packets.push(json!({"unparsed": line}));
                            continue;
                        }
                    };
                    c.packets.push(packet.clone());
                    if let Some(name) = packet.get("Command").and_then(Value::as_str) {
                        (vec![c.command(name, &packet)], false)
                    } else if let Some(name) = packet.get("Instruction").and_then(Value::as_str) {
                        (c.instruction(name, &packet).into_iter().collect(), false)
                    } else if packet.get("Communication").and_then(Value::as_str) == Some("FRC_Disconnect") {
                        c.buffer.clear();
                        c.initialized = false;
                        (vec![json!({"Communication": "FRC_Disconnect", "ErrorID": 0})], true)
                    } else {
                        (vec![json!({"Communication": "Unknown", "ErrorID": codes::INVALID_COMMAND})], false)
                    }
                };
                for reply in replies {
                    if write_line(&mut writer, &reply).await.is_err() {
                        return;
                    }
                }
                if disconnect {
                    return;
                }
            }
            _ = clock.tick() => {
                let now = tokio::time::Instant::now();
                let dt = (now - last).as_secs_f64();
                last = now;
                let (done, drop_now) = {
                    let mut c = lock(&controller);
                    let done = c.advance(dt);
                    let drop_now = std::mem::take(&mut c.drop_now);
                    if drop_now {
                        c.buffer.clear();
                        c.initialized = false;
                    }
                    (done, drop_now)
                };
                for reply in done {
                    if write_line(&mut writer, &reply).await.is_err() {
                        return;
                    }
                }
                if drop_now {
                    return;
                }
            }
        }
    }
}

/// The arm at `home` in its most central posture: IK from the middle of the joint ranges
/// and from quarter turns of each joint away from it, the solution nearest the middle
/// kept (a wrist flipped to its stop is a posture no operator leaves the arm in).
fn home_posture(chain: &Chain, home: &Pose) -> anyhow::Result<Vec<f64>> {
    let middle = chain.mid_range();
    let mut seeds = vec![middle.clone()];
    for joint in 0..middle.len() {
        for turn in [-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2] {
            let mut seed = middle.clone();
            seed[joint] += turn;
            seeds.push(seed);
        }
    }
    let off_centre =
        |q: &[f64]| -> f64 { q.iter().zip(&middle).map(|(a, b)| (a - b).powi(2)).sum() };
    seeds
        .iter()
        .filter_map(|seed| chain.inverse(home, seed).ok())
        .min_by(|a, b| off_centre(a).total_cmp(&off_centre(b)))
        .ok_or_else(|| anyhow::anyhow!("the home pose is out of the arm's reach"))
}

impl Emulator {
    /// Starts an emulated controller for `spec`'s arm at its home pose.
    pub fn start(spec: &RobotSpec, options: Options) -> anyhow::Result<Emulator> {
        let kinematics = spec
            .kinematics
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("robot `{}` declares no kinematics", spec.id))?;
        let chain = Chain::load(kinematics)?;
        let joints = home_posture(&chain, &spec.home)?;
        let controller = Arc::new(Mutex::new(Controller {
            chain,
            joints,
            j23_coupling: options.j23_coupling,
            tool: options.tool,
            servo_ready: true,
            tp_enabled: false,
            initialized: false,
            paused: false,
            next_sequence: 1,
            override_percent: 100.0,
            utool: 1,
            uframe: 0,
            buffer: VecDeque::new(),
            faults: VecDeque::new(),
            stalled: false,
            drop_now: false,
            packets: Vec::new(),
            outputs: Vec::new(),
            completed: 0,
            time_tag: 0,
        }));
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("drom-rmi-emulator")
            .enable_all()
            .build()?;
        let listener = runtime.block_on(TcpListener::bind(options.listen))?;
        let address = listener.local_addr()?;
        runtime.spawn(serve(listener, Arc::clone(&controller)));
        Ok(Emulator {
            address,
            controller,
            runtime: Some(runtime),
        })
    }

    /// Where `FRC_Connect` goes.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Injects a fault.
    pub fn inject(&self, fault: Fault) {
        lock(&self.controller).faults.push_back(fault);
    }

    /// Servos on or off (an emergency stop).
    pub fn set_servo_ready(&self, ready: bool) {
        lock(&self.controller).servo_ready = ready;
    }

    /// The teach pendant enabled or not.
    pub fn set_teach_pendant(&self, enabled: bool) {
        lock(&self.controller).tp_enabled = enabled;
    }

    /// The arm's joints, URDF convention, radians.
    pub fn joints(&self) -> Vec<f64> {
        lock(&self.controller).joints.clone()
    }

    /// The TCP pose.
    pub fn tcp(&self) -> Pose {
        lock(&self.controller).tcp()
    }

    /// Every packet received, in order.
    pub fn packets(&self) -> Vec<Value> {
        lock(&self.controller).packets.clone()
    }

    /// Every digital output written: port, on.
    pub fn outputs(&self) -> Vec<(u64, bool)> {
        lock(&self.controller).outputs.clone()
    }

    /// Instructions completed.
    pub fn completed(&self) -> u64 {
        lock(&self.controller).completed
    }

    /// Instructions buffered, the running one included.
    pub fn buffered(&self) -> usize {
        lock(&self.controller).buffer.len()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_timeout(Duration::from_millis(100));
        }
    }
}
