//! DROM's live view: what the executor does, as a [rerun](https://rerun.io) recording.
//!
//! A [`Recorder`] is a [`drom_host::executor::Observer`]: given to a
//! [`drom_host::executor::RobotExecutor`], it logs
//!
//! - `world/objects/<id>`: every object as a labelled box, after each call;
//! - `world/arm`: the arm as a line through its joints, animated along each motion, and
//!   `world/tcp`, the hand;
//! - `world/calls/<step>_<skill>/candidates`: every candidate trajectory the model drew
//!   for the call (grey), and `.../executed`: the one sent (green);
//! - `camera`: the simulator's picture after each call, when the executor writes frames;
//! - `gripper`: the commanded gripper (−1 open, +1 closed) over time;
//! - `log`: one line per call with its outcome.
//!
//! on two timelines: `sim_time` (seconds of robot motion, calls laid end to end) and
//! `call` (the call's number). Where it goes is a list of [`Sink`]s: an `.rrd` file, a
//! viewer spawned from `PATH` (`pip install rerun-sdk`), or a viewer at a gRPC address.
#![deny(missing_docs)]

use std::path::PathBuf;

use drom_core::{Scene, Waypoint};
use drom_host::executor::{ArmMotion, Executed, Moment, Observer};
use rerun::sink::LogSink;
use rerun::{
    Boxes3D, Color, EncodedImage, LineStrips3D, Points3D, RecordingStream, RotationAxisAngle,
    Scalars, TextLog,
};

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file, written as the session goes (open it with `rerun FILE`).
    File(PathBuf),
    /// A rerun viewer started from `PATH` (or one already listening on the default port).
    Spawn,
    /// A viewer listening at this gRPC proxy address
    /// (`rerun+http://127.0.0.1:9876/proxy`: what `rerun` prints when it starts).
    Connect(String),
}

/// How long a call's flush waits for a slow viewer before the robot goes on.
const CALL_FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// The address a viewer started by hand listens at.
pub const DEFAULT_VIEWER_URL: &str = rerun::DEFAULT_CONNECT_URL;

/// A recording could not be opened or flushed.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The `.rrd` file cannot be created.
    #[error("cannot write the recording {path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rerun::sink::FileSinkError,
    },
    /// No viewer could be started.
    #[error(
        "cannot start a rerun viewer ({source}); install one with `pip install rerun-sdk==0.36.3`, or record to a file instead"
    )]
    Spawn {
        /// Why.
        source: rerun::SpawnError,
    },
    /// The address is not a viewer's gRPC proxy address.
    #[error("`{url}` is not a rerun viewer address (like `{DEFAULT_VIEWER_URL}`): {why}")]
    Address {
        /// The address given.
        url: String,
        /// Why it is not one.
        why: String,
    },
    /// Something else in rerun.
    #[error("rerun: {0}")]
    Rerun(String),
}

/// Logs an executor's calls to rerun; see the crate docs for what goes where.
pub struct Recorder {
    stream: RecordingStream,
    /// Seconds of motion logged so far: where the next call starts on `sim_time`.
    clock_s: f64,
    calls: i64,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("clock_s", &self.clock_s)
            .field("calls", &self.calls)
            .finish_non_exhaustive()
    }
}

/// Half sizes (m) an object of this type is drawn with: the simulator's geometry where
/// it has one, else a hand-sized box.
fn half_size(kind: &str) -> [f32; 3] {
    match kind {
        "cube" => [0.025, 0.025, 0.025],
        "drawer" => [0.10, 0.15, 0.04],
        "cup" | "mug" => [0.04, 0.04, 0.05],
        "bottle" => [0.03, 0.03, 0.10],
        "container" | "pot" => [0.08, 0.08, 0.05],
        "battery" => [0.03, 0.05, 0.02],
        "shelf" => [0.10, 0.20, 0.01],
        _ => [0.03, 0.03, 0.02],
    }
}

/// Cubes are named after their colour; other objects are drawn in a neutral tone.
fn color(id: &str) -> Color {
    let [r, g, b] = match id {
        "red" => [220, 40, 40],
        "green" => [40, 170, 60],
        "blue" => [40, 80, 220],
        "yellow" => [230, 200, 30],
        "purple" => [140, 60, 190],
        "gray" | "grey" => [130, 130, 130],
        "black" => [30, 30, 30],
        _ => [170, 150, 120],
    };
    Color::from_rgb(r, g, b)
}

fn position(w: &Waypoint) -> [f32; 3] {
    [w.0[0] as f32, w.0[1] as f32, w.0[2] as f32]
}

fn points(line: &[[f64; 3]]) -> Vec<[f32; 3]> {
    line.iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect()
}

/// An entity path part from free text (a skill id is one already; this keeps it so).
fn path_part(text: &str) -> String {
    text.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

impl Recorder {
    /// A recording named `name` going to every one of `sinks` (none: kept nowhere).
    pub fn open(name: &str, sinks: &[Sink]) -> Result<Recorder, ViewerError> {
        let mut targets: Vec<Box<dyn LogSink>> = Vec::new();
        for sink in sinks {
            match sink {
                Sink::File(path) => {
                    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                        // A folder that cannot be made is reported by the file sink below.
                        let _ = std::fs::create_dir_all(parent);
                    }
                    let file =
                        rerun::sink::FileSink::new(path).map_err(|source| ViewerError::File {
                            path: path.clone(),
                            source,
                        })?;
                    targets.push(Box::new(file));
                }
                Sink::Spawn => {
                    let options = rerun::SpawnOptions::default();
                    rerun::spawn(&options).map_err(|source| ViewerError::Spawn { source })?;
                    let url = format!("rerun+http://{}/proxy", options.connect_addr());
                    targets.push(Box::new(grpc_sink(&url)?));
                }
                Sink::Connect(url) => targets.push(Box::new(grpc_sink(url)?)),
            }
        }
        let stream = rerun::RecordingStreamBuilder::new("drom")
            .recording_name(name)
            .set_sinks(targets)
            .map_err(|e| ViewerError::Rerun(e.to_string()))?;
        // Robot base frame: z up.
        stream
            .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|e| ViewerError::Rerun(e.to_string()))?;
        Ok(Recorder {
            stream,
            clock_s: 0.0,
            calls: 0,
        })
    }

    /// Sends everything logged so far on (to the file or the viewer), waiting at most
    /// `timeout` for a viewer to take it.
    pub fn flush(&self, timeout: std::time::Duration) -> Result<(), ViewerError> {
        self.stream
            .flush_with_timeout(timeout)
            .map_err(|e| ViewerError::Rerun(e.to_string()))
    }

    fn at(&self, offset_s: f64) {
        self.stream.set_time_sequence("call", self.calls);
        self.stream
            .set_duration_secs("sim_time", self.clock_s + offset_s);
    }

    /// Rerun reports logging failures itself; a view that misses a frame must not stop
    /// the robot.
    fn log(&self, entity: &str, what: &impl rerun::AsComponents) {
        if let Err(error) = self.stream.log(entity, what) {
            tracing::warn!(%error, entity, "rerun");
        }
    }

    fn scene(&self, scene: &Scene) {
        for object in &scene.objects {
            let p = object.pose.position;
            let half = half_size(&object.kind);
            let center = [p[0] as f32, p[1] as f32, p[2] as f32 + half[2]];
            self.log(
                &format!("world/objects/{}", path_part(&object.id.0)),
                &Boxes3D::from_centers_and_half_sizes([center], [half])
                    .with_rotation_axis_angles([RotationAxisAngle::new(
                        [0.0, 0.0, 1.0],
                        rerun::Angle::from_radians(object.pose.yaw_rad as f32),
                    )])
                    .with_colors([color(&object.id.0)])
                    .with_labels([object.id.0.clone()]),
            );
        }
    }

    fn arm(&self, line: &[[f64; 3]]) {
        if line.is_empty() {
            return;
        }
        self.log(
            "world/arm",
            &LineStrips3D::new([points(line)])
                .with_colors([Color::from_rgb(230, 230, 230)])
                .with_radii([0.012]),
        );
    }

    fn tcp(&self, position: [f32; 3]) {
        self.log(
            "world/tcp",
            &Points3D::new([position])
                .with_colors([Color::from_rgb(255, 140, 0)])
                .with_radii([0.015]),
        );
    }

    fn moment(&self, moment: &Moment<'_>) {
        self.scene(moment.scene);
        self.arm(&moment.arm);
        let p = moment.tcp.position;
        self.tcp([p.x as f32, p.y as f32, p.z as f32]);
        self.log("gripper", &Scalars::single(moment.gripper));
        if let Some(picture) = moment.picture {
            match EncodedImage::from_file(picture) {
                Ok(image) => self.log("camera", &image),
                Err(error) => {
                    tracing::warn!(%error, picture = %picture.display(), "no picture for rerun");
                }
            }
        }
    }
}

fn grpc_sink(url: &str) -> Result<rerun::sink::GrpcSink, ViewerError> {
    let uri: rerun::external::re_uri::ProxyUri =
        url.parse()
            .map_err(|e: rerun::external::re_uri::Error| ViewerError::Address {
                url: url.to_string(),
                why: e.to_string(),
            })?;
    Ok(rerun::sink::GrpcSink::new(uri))
}

impl Observer for Recorder {
    fn start(&mut self, moment: &Moment<'_>) {
        self.at(0.0);
        self.moment(moment);
        self.log(
            "log",
            &TextLog::new("start").with_level(rerun::TextLogLevel::INFO),
        );
    }

    fn call(&mut self, executed: &Executed, motion: &ArmMotion, after: &Moment<'_>) {
        self.calls += 1;
        self.at(0.0);
        let call = format!(
            "world/calls/{:02}_{}",
            executed.call.step,
            path_part(&executed.call.skill)
        );
        if !executed.candidates.is_empty() {
            let strips: Vec<Vec<[f32; 3]>> = executed
                .candidates
                .iter()
                .map(|candidate| candidate.iter().map(position).collect())
                .collect();
            self.log(
                &format!("{call}/candidates"),
                &LineStrips3D::new(strips)
                    .with_colors([Color::from_unmultiplied_rgba(160, 160, 160, 140)])
                    .with_radii([0.002]),
            );
        }
        if !executed.samples.is_empty() {
            let path: Vec<[f32; 3]> = executed
                .samples
                .iter()
                .map(|s| [s[1] as f32, s[2] as f32, s[3] as f32])
                .collect();
            self.log(
                &format!("{call}/executed"),
                &LineStrips3D::new([path])
                    .with_colors([Color::from_rgb(40, 200, 80)])
                    .with_radii([0.004]),
            );
        }
        // The hand and the gripper along the motion, then the arm where the solver put it.
        for sample in &executed.samples {
            self.at(sample[0]);
            self.tcp([sample[1] as f32, sample[2] as f32, sample[3] as f32]);
            self.log("gripper", &Scalars::single(sample[8]));
        }
        for (t, line) in motion {
            self.at(*t);
            self.arm(line);
        }
        let duration = executed.samples.last().map_or(0.0, |s| s[0]);
        self.clock_s += duration;
        self.at(0.0);
        self.moment(after);
        let outcome = &executed.outcome;
        let level = if outcome.success {
            rerun::TextLogLevel::INFO
        } else {
            rerun::TextLogLevel::ERROR
        };
        self.log(
            "log",
            &TextLog::new(format!(
                "step {}: {}  {}  {}",
                executed.call.step,
                executed.call.display(),
                if outcome.success { "ok" } else { "FAILED" },
                outcome.detail
            ))
            .with_level(level),
        );
        // A session may be killed between calls: each call reaches the file whole.
        if let Err(error) = self.flush(CALL_FLUSH_TIMEOUT) {
            tracing::warn!(%error, "rerun flush");
        }
    }
}
