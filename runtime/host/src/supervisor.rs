//! Driver calls under supervision. Each call runs on the driver's own thread, so a call
//! that never returns cannot hang the host; a stop request reaches a motion in progress;
//! a motion that runs far past its planned duration is stopped by a watchdog.
//!
//! A motion ends early in one of three ways, each followed by [`Driver::stop`]:
//! - a stop request through a [`Stopper`] (Ctrl-C, `:stop` in `drom dev`);
//! - the watchdog: the motion still running `factor × planned + slack` after it began;
//! - the caller's own progress callback answering [`Flow::Cancel`].
//!
//! The driver learns of it at its next progress report (the SDK asks drivers for one at
//! least every 10 ms of motion). A driver that has not returned `stop_grace` after that,
//! or any other call that overruns `call_timeout`, is declared hung: the host gets an
//! error at once and every later call on that connection is refused (reopen the robot).
//! A stop request stays in force, refusing every motion, until [`Stopper::clear`]: the
//! rest of a stopped script does not run.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use drom_core::robot::MotionLimits;
use drom_plugin_sdk::{
    Driver, ExecutionReport, Flow, PluginError, ResetRequest, RobotDescription, RobotState,
    TimedTrajectory,
};

/// How long a cancelled motion may take to come to rest and return.
pub const STOP_GRACE: Duration = Duration::from_secs(2);

#[derive(Debug, Default)]
struct StopState {
    requested: AtomicBool,
    /// When and why, for the first request since the last clear.
    detail: Mutex<Option<(Instant, String)>>,
}

/// Asks a robot to stop: cheap to clone, callable from any thread (a signal handler's
/// thread, a terminal reader).
#[derive(Debug, Clone, Default)]
pub struct Stopper(Arc<StopState>);

impl Stopper {
    /// A stopper nothing has asked yet.
    pub fn new() -> Stopper {
        Stopper::default()
    }

    /// Stops the motion in progress, if any, and refuses every motion after it until
    /// [`Stopper::clear`]. `why` is what the user is told (`Ctrl-C`, `:stop`).
    pub fn request(&self, why: &str) {
        if let Ok(mut detail) = self.0.detail.lock()
            && detail.is_none()
        {
            *detail = Some((Instant::now(), why.to_string()));
        }
        self.0.requested.store(true, Ordering::SeqCst);
    }

    /// Lets motions run again: the start of the next command.
    pub fn clear(&self) {
        if let Ok(mut detail) = self.0.detail.lock() {
            *detail = None;
        }
        self.0.requested.store(false, Ordering::SeqCst);
    }

    /// Whether a stop is in force.
    pub fn is_requested(&self) -> bool {
        self.0.requested.load(Ordering::SeqCst)
    }

    /// When and why the stop in force was asked for.
    fn detail(&self) -> Option<(Instant, String)> {
        self.0.detail.lock().ok().and_then(|detail| detail.clone())
    }
}

/// The deadlines calls run under.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deadlines {
    /// A motion planned for `d` seconds is stopped `factor × d + slack` after it began.
    pub motion_factor: f64,
    /// See [`Deadlines::motion_factor`].
    pub motion_slack: Duration,
    /// Every other call (state, stop, reset, query) must answer within this.
    pub call_timeout: Duration,
    /// A cancelled motion must return within this.
    pub stop_grace: Duration,
}

impl Deadlines {
    /// The robot's deadlines from its `robot.yaml` limits.
    pub fn of(limits: &MotionLimits) -> Deadlines {
        Deadlines {
            motion_factor: limits.watchdog_factor,
            motion_slack: Duration::from_secs_f64(limits.watchdog_slack_s),
            call_timeout: Duration::from_secs_f64(limits.call_timeout_s),
            stop_grace: STOP_GRACE,
        }
    }

    fn motion(&self, planned_s: f64) -> Duration {
        Duration::from_secs_f64((planned_s.max(0.0) * self.motion_factor).min(1e6))
            + self.motion_slack
    }
}

/// Why a motion was ended early, and how long the stop took.
#[derive(Debug, Clone, PartialEq)]
pub struct StopRecord {
    /// `Ctrl-C`, `:stop`, `watchdog`, `caller`.
    pub reason: String,
    /// From the request (or the watchdog's deadline) to [`Driver::stop`] having returned.
    pub latency: Duration,
    /// Whether a motion was running when the stop came.
    pub during_motion: bool,
}

type Job<D> = Box<dyn FnOnce(&mut D) + Send>;

/// What the driver's thread reports during a motion.
enum Motion {
    Progress(f64),
    Done(Result<ExecutionReport, PluginError>),
}

/// A driver on its own thread, every call under a deadline, stoppable mid-motion.
pub struct Supervised<D> {
    jobs: mpsc::Sender<Job<D>>,
    /// Set once a call overran its deadline: the driver's thread is stuck in it.
    hung: Mutex<Option<String>>,
    stopper: Stopper,
    deadlines: Deadlines,
    last_stop: Option<StopRecord>,
}

impl<D: Driver + 'static> Supervised<D> {
    /// Moves `driver` to a thread of its own; `Err` when the thread cannot start.
    pub fn new(driver: D, deadlines: Deadlines) -> std::io::Result<Supervised<D>> {
        let (jobs, inbox) = mpsc::channel::<Job<D>>();
        std::thread::Builder::new()
            .name("drom-driver".to_string())
            .spawn(move || {
                let mut driver = driver;
                while let Ok(job) = inbox.recv() {
                    // A panicking job drops its answer channel: the caller hears of it.
                    let _ = catch_unwind(AssertUnwindSafe(|| job(&mut driver)));
                }
            })?;
        Ok(Supervised {
            jobs,
            hung: Mutex::new(None),
            stopper: Stopper::new(),
            deadlines,
            last_stop: None,
        })
    }
}

impl<D: Driver + 'static> Supervised<D> {
    /// What stops this robot.
    pub fn stopper(&self) -> Stopper {
        self.stopper.clone()
    }

    /// The deadlines in force.
    pub fn deadlines(&self) -> &Deadlines {
        &self.deadlines
    }

    /// The last motion ended early, if any.
    pub fn last_stop(&self) -> Option<&StopRecord> {
        self.last_stop.as_ref()
    }

    fn refuse_if_hung(&self) -> Result<(), PluginError> {
        match self.hung.lock().ok().and_then(|hung| hung.clone()) {
            Some(what) => Err(PluginError::failed(format!(
                "the driver stopped answering during `{what}` and is not called again; reconnect the robot"
            ))),
            None => Ok(()),
        }
    }

    fn mark_hung(&self, what: &str) {
        if let Ok(mut hung) = self.hung.lock() {
            *hung = Some(what.to_string());
        }
        tracing::error!(call = what, "the driver did not answer in time");
    }

    /// Runs `body` on the driver's thread and waits at most `timeout` for it.
    fn call<R: Send + 'static>(
        &self,
        what: &'static str,
        timeout: Duration,
        body: impl FnOnce(&mut D) -> Result<R, PluginError> + Send + 'static,
    ) -> Result<R, PluginError> {
        self.refuse_if_hung()?;
        let (answer, answered) = mpsc::sync_channel(1);
        self.jobs
            .send(Box::new(move |driver: &mut D| {
                let _ = answer.send(body(driver));
            }))
            .map_err(|_| PluginError::failed("the driver's thread is gone"))?;
        match answered.recv_timeout(timeout) {
            Ok(result) => result,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                self.mark_hung(what);
                Err(PluginError::failed(format!(
                    "`{what}` did not answer within {:.1} s; the driver is treated as hung",
                    timeout.as_secs_f64()
                )))
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => Err(PluginError::failed(format!(
                "`{what}` panicked in the host's driver thread"
            ))),
        }
    }

    /// Stops the arm after a motion ended early, recording how long it took from `since`.
    fn stop_after(&mut self, reason: String, since: Instant, during_motion: bool) {
        let stopped = self.call("stop", self.deadlines.call_timeout, |driver| driver.stop());
        if let Err(error) = &stopped {
            tracing::error!("stopping the arm after `{reason}`: {error}");
        }
        let latency = since.elapsed();
        tracing::info!(%reason, latency_ms = latency.as_secs_f64() * 1e3, "arm stopped");
        self.last_stop = Some(StopRecord {
            reason,
            latency,
            during_motion,
        });
    }
}

impl<D: Driver + 'static> Driver for Supervised<D> {
    fn describe(&self) -> Result<RobotDescription, PluginError> {
        self.call("describe", self.deadlines.call_timeout, |driver| {
            driver.describe()
        })
    }

    fn state(&mut self) -> Result<RobotState, PluginError> {
        self.call("state", self.deadlines.call_timeout, |driver| {
            driver.state()
        })
    }

    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        self.refuse_if_hung()?;
        if let Some((asked, why)) = self.stopper.detail() {
            self.stop_after(why.clone(), asked, false);
            return Err(PluginError::cancelled(format!(
                "stopped ({why}): no motion runs until the next command"
            )));
        }
        let started = Instant::now();
        let deadline = started + self.deadlines.motion(trajectory.duration_s());
        // The driver's thread reads both flags at each progress report; the host's side
        // only forwards progress and watches for a driver that never reports.
        let cancel = Arc::new(AtomicBool::new(false));
        let (events, inbox) = mpsc::channel::<Motion>();
        let job_trajectory = trajectory.clone();
        let (job_cancel, job_stopper) = (Arc::clone(&cancel), self.stopper.clone());
        self.jobs
            .send(Box::new(move |driver: &mut D| {
                let reporter = events.clone();
                let mut report = |fraction: f64| {
                    let _ = reporter.send(Motion::Progress(fraction));
                    if job_cancel.load(Ordering::SeqCst)
                        || job_stopper.is_requested()
                        || Instant::now() >= deadline
                    {
                        Flow::Cancel
                    } else {
                        Flow::Continue
                    }
                };
                let result = driver.execute(&job_trajectory, &mut report);
                let _ = events.send(Motion::Done(result));
            }))
            .map_err(|_| PluginError::failed("the driver's thread is gone"))?;
        // Why the motion is being ended, and since when.
        let mut ending: Option<(String, Instant)> = None;
        let poll = Duration::from_millis(5);
        let result = loop {
            match inbox.recv_timeout(poll) {
                Ok(Motion::Progress(fraction)) => {
                    if ending.is_none() && progress(fraction) == Flow::Cancel {
                        cancel.store(true, Ordering::SeqCst);
                        ending = Some(("caller".to_string(), Instant::now()));
                    }
                }
                Ok(Motion::Done(result)) => break result,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    break Err(PluginError::failed(
                        "`execute` panicked in the host's driver thread",
                    ));
                }
            }
            if ending.is_none() {
                if let Some((asked, why)) = self.stopper.detail() {
                    ending = Some((why, asked));
                } else if Instant::now() >= deadline {
                    ending = Some(("watchdog".to_string(), deadline));
                }
                if ending.is_some() {
                    cancel.store(true, Ordering::SeqCst);
                }
            }
            if let Some((_, since)) = &ending
                && since.elapsed() > self.deadlines.stop_grace
            {
                self.mark_hung("execute");
                return Err(PluginError::failed(format!(
                    "the driver did not stop within {:.1} s of being asked; it is treated as hung: make sure the arm is at rest, then reconnect",
                    self.deadlines.stop_grace.as_secs_f64()
                )));
            }
        };
        // The driver may have noticed the stop before the host's side did.
        if ending.is_none()
            && let Some((asked, why)) = self.stopper.detail()
        {
            ending = Some((why, asked));
        }
        if ending.is_none() && Instant::now() >= deadline {
            ending = Some(("watchdog".to_string(), deadline));
        }
        let Some((reason, since)) = ending else {
            return result;
        };
        self.stop_after(reason.clone(), since, true);
        if reason == "caller" {
            return result;
        }
        let ran = started.elapsed().as_secs_f64();
        let detail = match &result {
            Ok(_) => "it had just finished".to_string(),
            Err(error) => error.message.clone(),
        };
        match reason.as_str() {
            "watchdog" => Err(PluginError::failed(format!(
                "watchdog: the motion planned for {:.2} s was still running after {ran:.2} s and was stopped ({detail})",
                trajectory.duration_s()
            ))),
            _ => Err(PluginError::cancelled(format!(
                "stopped ({reason}) after {ran:.2} s: {detail}"
            ))),
        }
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.call("stop", self.deadlines.call_timeout, |driver| driver.stop())
    }

    fn reset(&mut self, request: &ResetRequest) -> Result<(), PluginError> {
        let request = request.clone();
        self.call("reset", self.deadlines.call_timeout, move |driver| {
            driver.reset(&request)
        })
    }

    fn query(&mut self, question: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        let question = question.clone();
        self.call("query", self.deadlines.call_timeout, move |driver| {
            driver.query(&question)
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicUsize;

    use drom_plugin_sdk::JointInfo;

    use super::*;

    /// Follows a trajectory in wall-clock time `slowdown ×` its own, reporting progress
    /// every 5 ms; or, `hang`, sleeps through it without a word.
    struct Timed {
        slowdown: f64,
        hang: bool,
        stops: Arc<AtomicUsize>,
        /// How far the last motion got, 0..1.
        reached: Arc<Mutex<f64>>,
    }

    fn state() -> RobotState {
        RobotState {
            tcp: [0.3, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0],
            gripper: -1.0,
            joints: vec![0.0; 7],
            time_s: 0.0,
        }
    }

    impl Driver for Timed {
        fn describe(&self) -> Result<RobotDescription, PluginError> {
            Ok(RobotDescription {
                robot: "timed".to_string(),
                joints: vec![JointInfo {
                    name: "j".to_string(),
                    lower: -1.0,
                    upper: 1.0,
                    max_velocity: 1.0,
                }],
                control_rate_hz: 200.0,
                simulated: false,
            })
        }

        fn state(&mut self) -> Result<RobotState, PluginError> {
            if self.hang {
                std::thread::sleep(Duration::from_secs(5));
            }
            Ok(state())
        }

        fn execute(
            &mut self,
            trajectory: &TimedTrajectory,
            progress: &mut dyn FnMut(f64) -> Flow,
        ) -> Result<ExecutionReport, PluginError> {
            let wall = trajectory.duration_s() * self.slowdown;
            let started = Instant::now();
            if self.hang {
                std::thread::sleep(Duration::from_secs(5));
            }
            loop {
                let fraction = (started.elapsed().as_secs_f64() / wall).min(1.0);
                *self.reached.lock().unwrap() = fraction;
                if progress(fraction) == Flow::Cancel {
                    return Err(PluginError::cancelled(format!(
                        "cancelled at {fraction:.2}"
                    )));
                }
                if fraction >= 1.0 {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            Ok(ExecutionReport {
                duration_s: trajectory.duration_s(),
                max_tracking_error_m: 0.0,
                end: state(),
                collisions: Vec::new(),
            })
        }

        fn stop(&mut self) -> Result<(), PluginError> {
            self.stops.fetch_add(1, Ordering::SeqCst);
            Ok(())
        }
    }

    struct Probe {
        driver: Supervised<Timed>,
        stops: Arc<AtomicUsize>,
        reached: Arc<Mutex<f64>>,
    }

    fn supervised(slowdown: f64, hang: bool, deadlines: Deadlines) -> Probe {
        let stops = Arc::new(AtomicUsize::new(0));
        let reached = Arc::new(Mutex::new(0.0));
        let driver = Timed {
            slowdown,
            hang,
            stops: Arc::clone(&stops),
            reached: Arc::clone(&reached),
        };
        Probe {
            driver: Supervised::new(driver, deadlines).unwrap(),
            stops,
            reached,
        }
    }

    fn deadlines() -> Deadlines {
        Deadlines::of(&MotionLimits::default())
    }

    /// Still for `seconds`.
    fn trajectory(seconds: f64) -> TimedTrajectory {
        let at = |t: f64| [t, 0.3, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, -1.0];
        TimedTrajectory::new(vec![at(0.0), at(seconds)]).unwrap()
    }

    #[test]
    fn a_stop_request_ends_a_motion_in_progress_then_stops_the_arm() {
        let mut probe = supervised(1.0, false, deadlines());
        let stopper = probe.driver.stopper();
        let asker = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(100));
            stopper.request("test");
        });
        let error = probe
            .driver
            .execute(&trajectory(5.0), &mut |_| Flow::Continue)
            .unwrap_err();
        asker.join().unwrap();
        assert_eq!(error.kind, drom_plugin_sdk::ErrorKind::Cancelled, "{error}");
        assert!(error.message.starts_with("stopped (test)"), "{error}");
        assert!(*probe.reached.lock().unwrap() < 0.5);
        assert_eq!(probe.stops.load(Ordering::SeqCst), 1);
        let record = probe.driver.last_stop().unwrap();
        assert_eq!(record.reason, "test");
        assert!(record.during_motion);
    }

    #[test]
    fn after_a_stop_nothing_moves_until_it_is_cleared() {
        let mut probe = supervised(0.0, false, deadlines());
        let stopper = probe.driver.stopper();
        stopper.request(":stop");
        let error = probe
            .driver
            .execute(&trajectory(1.0), &mut |_| Flow::Continue)
            .unwrap_err();
        assert!(
            error
                .message
                .contains("no motion runs until the next command"),
            "{error}"
        );
        assert_eq!(
            *probe.reached.lock().unwrap(),
            0.0,
            "the driver was not asked"
        );
        assert_eq!(probe.stops.load(Ordering::SeqCst), 1);
        stopper.clear();
        probe
            .driver
            .execute(&trajectory(0.05), &mut |_| Flow::Continue)
            .unwrap();
        assert_eq!(*probe.reached.lock().unwrap(), 1.0);
    }

    #[test]
    fn the_watchdog_stops_a_motion_that_overruns_its_plan() {
        let deadlines = Deadlines {
            motion_factor: 1.0,
            motion_slack: Duration::from_millis(100),
            ..deadlines()
        };
        // Planned 0.2 s, runs 1 s.
        let mut probe = supervised(5.0, false, deadlines);
        let error = probe
            .driver
            .execute(&trajectory(0.2), &mut |_| Flow::Continue)
            .unwrap_err();
        assert_eq!(error.kind, drom_plugin_sdk::ErrorKind::Failed, "{error}");
        assert!(
            error
                .message
                .starts_with("watchdog: the motion planned for 0.20 s was still running"),
            "{error}"
        );
        assert!(*probe.reached.lock().unwrap() < 1.0);
        assert_eq!(probe.stops.load(Ordering::SeqCst), 1);
        assert_eq!(probe.driver.last_stop().unwrap().reason, "watchdog");
    }

    #[test]
    fn the_caller_can_cancel_too() {
        let mut probe = supervised(1.0, false, deadlines());
        let error = probe
            .driver
            .execute(&trajectory(5.0), &mut |fraction| {
                if fraction > 0.01 {
                    Flow::Cancel
                } else {
                    Flow::Continue
                }
            })
            .unwrap_err();
        assert_eq!(error.kind, drom_plugin_sdk::ErrorKind::Cancelled, "{error}");
        assert_eq!(probe.stops.load(Ordering::SeqCst), 1);
    }

    #[test]
    fn a_driver_that_never_answers_is_declared_hung_and_not_called_again() {
        let deadlines = Deadlines {
            motion_factor: 1.0,
            motion_slack: Duration::from_millis(50),
            call_timeout: Duration::from_millis(200),
            stop_grace: Duration::from_millis(200),
        };
        let mut probe = supervised(1.0, true, deadlines);
        let started = Instant::now();
        let error = probe
            .driver
            .execute(&trajectory(0.1), &mut |_| Flow::Continue)
            .unwrap_err();
        assert!(
            started.elapsed() < Duration::from_secs(4),
            "the host waited it out"
        );
        assert!(error.message.contains("treated as hung"), "{error}");
        let error = probe.driver.state().unwrap_err();
        assert!(
            error.message.contains("stopped answering during `execute`"),
            "{error}"
        );
        // A call other than a motion that hangs is timed out the same way.
        let mut probe = supervised(1.0, true, deadlines);
        let error = probe.driver.state().unwrap_err();
        assert!(
            error
                .message
                .contains("`state` did not answer within 0.2 s"),
            "{error}"
        );
    }
}
