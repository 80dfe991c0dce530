//! Stop latency in simulation: a stop requested at a random point of a motion, timed to
//! the driver's `stop` having returned. Prints p50/p99/max over N stops (default 200,
//! `DROM_STOPS=N`).
//!
//! `cargo bench -p drom-plugin-mujoco --bench stop_latency`
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use drom_core::robot::load_robot;
use drom_host::robot::Robot;
use drom_plugin_sdk::{Driver, Flow, ResetRequest};

fn main() {
    let n: usize = std::env::var("DROM_STOPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let mut spec = load_robot(&common::root().join("robots/panda/robot.yaml")).unwrap();
    common::in_world(&mut spec, "stop-latency");
    let mut robot = Robot::open(&spec, common::search()).unwrap();
    let stopper = robot.stopper();
    let reset = |robot: &mut Robot| {
        robot
            .driver
            .reset(&ResetRequest::new("cubes", Vec::new(), 0))
            .unwrap();
    };
    // A 3 s descent from home, straight down 20 cm, sampled at 50 Hz.
    let descent = |robot: &mut Robot| {
        let tcp = robot.driver.state().unwrap().tcp;
        let samples: Vec<[f64; 9]> = (0..=150)
            .map(|k| {
                let s = k as f64 / 150.0;
                let z = tcp[2] - 0.2 * s * s * (3.0 - 2.0 * s);
                [
                    3.0 * s,
                    tcp[0],
                    tcp[1],
                    z,
                    tcp[3],
                    tcp[4],
                    tcp[5],
                    tcp[6],
                    -1.0,
                ]
            })
            .collect();
        robot.driver.envelope().admit(samples).unwrap()
    };
    reset(&mut robot);
    let trajectory = descent(&mut robot);
    let started = Instant::now();
    robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap();
    let wall = started.elapsed();
    println!(
        "a 3.0 s motion runs in {:.0} ms of wall time here",
        wall.as_secs_f64() * 1e3
    );
    // Deterministic points along the motion (a Weyl sequence).
    let mut latencies: Vec<Duration> = Vec::new();
    let mut finished_first = 0;
    let tolerance_mm = spec.limits.start_tolerance_m * 1e3;
    let (mut stale_refused, mut stale_admitted_beyond, mut within_tolerance) = (0, 0, 0);
    let mut offsets_mm: Vec<f64> = Vec::new();
    for i in 0..n {
        reset(&mut robot);
        stopper.clear();
        let trajectory = descent(&mut robot);
        let fraction = (0.05 + 0.618_033_988_7 * i as f64) % 0.9;
        let asker = stopper.clone();
        let delay = wall.mul_f64(fraction);
        let thread = std::thread::spawn(move || {
            std::thread::sleep(delay);
            asker.request("bench");
        });
        let result = robot.driver.execute(&trajectory, &mut |_| Flow::Continue);
        thread.join().unwrap();
        match (result, robot.driver.inner().last_stop()) {
            (Err(_), Some(record)) if record.during_motion => latencies.push(record.latency),
            _ => finished_first += 1,
        }
        // Start continuity: the trajectory planned before the stop, sent again from where
        // the arm stopped, must be refused unless the arm is within the start tolerance
        // of its first sample.
        stopper.clear();
        let here = robot.driver.state().unwrap().tcp;
        let first = trajectory.samples()[0];
        let offset_mm = ((here[0] - first[1]).powi(2)
            + (here[1] - first[2]).powi(2)
            + (here[2] - first[3]).powi(2))
        .sqrt()
            * 1e3;
        let stale = robot.driver.execute(&trajectory, &mut |_| Flow::Continue);
        let refused = stale
            .as_ref()
            .is_err_and(|e| e.message.contains("refused by the safety envelope"));
        if offset_mm > tolerance_mm {
            if refused {
                stale_refused += 1;
            } else {
                stale_admitted_beyond += 1;
            }
        } else {
            within_tolerance += 1;
        }
        offsets_mm.push(offset_mm);
    }
    latencies.sort();
    let at = |q: f64| {
        latencies
            .get(((latencies.len() as f64 - 1.0) * q).round() as usize)
            .map_or(f64::NAN, |d| d.as_secs_f64() * 1e3)
    };
    println!(
        "stop latency over {} stops mid-motion ({finished_first} motions ended first): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        latencies.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    );
    offsets_mm.sort_by(f64::total_cmp);
    let offset_at = |q: f64| offsets_mm[((offsets_mm.len() as f64 - 1.0) * q).round() as usize];
    println!(
        "start continuity: the pre-stop trajectory sent again from where the arm stopped ({:.1} mm away at the median, {:.1} mm at p99): refused {stale_refused} of {} beyond the {tolerance_mm:.0} mm tolerance, admitted {stale_admitted_beyond}; {within_tolerance} within it (admitted, as they should be)",
        offset_at(0.5),
        offset_at(0.99),
        stale_refused + stale_admitted_beyond
    );
}
