//! Stop latency through the host against the RMI emulator: a stop requested at a point of
//! a motion, timed to the driver's `stop` (FRC_Abort, FRC_Initialize) having returned.
//! Prints p50/p99/max over N stops (default 100, `DROM_STOPS=N`).
//!
//! `cargo bench -p drom-plugin-fanuc --bench stop_latency`
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Duration;

use drom_core::robot::PluginUse;
use drom_host::plugin::SearchPath;
use drom_host::robot::Robot;
use drom_plugin_sdk::{Driver, Flow};
use serde_json::json;

fn main() {
    let n: usize = std::env::var("DROM_STOPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let status = std::process::Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "-p", "drom-plugin-fanuc"])
        .status()
        .unwrap();
    assert!(status.success());
    let exe = std::env::current_exe().unwrap();
    let search = SearchPath(vec![exe.parent().unwrap().parent().unwrap().to_path_buf()]);
    let mut spec = common::crx();
    let emulator = common::emulator();
    spec.driver = Some(PluginUse {
        plugin: "fanuc".to_string(),
        config: serde_yaml::to_value(json!({
            "address": emulator.address().ip().to_string(),
            "port": emulator.address().port(),
        }))
        .unwrap(),
    });
    let mut robot = Robot::open(&spec, &search).unwrap();
    let stopper = robot.stopper();
    let mut latencies: Vec<Duration> = Vec::new();
    let mut finished_first = 0;
    for i in 0..n {
        stopper.clear();
        // Down and up 10 cm in turns, 1 s each.
        let tcp = robot.driver.state().unwrap().tcp;
        let dz = if i % 2 == 0 { 0.10 } else { -0.10 };
        let samples: Vec<[f64; 9]> = (0..=50)
            .map(|k| {
                let s = k as f64 / 50.0;
                let z = tcp[2] - dz * s * s * (3.0 - 2.0 * s);
                [s, tcp[0], tcp[1], z, tcp[3], tcp[4], tcp[5], tcp[6], -1.0]
            })
            .collect();
        let trajectory = robot.driver.envelope().admit(samples).unwrap();
        // Deterministic points along the motion (a Weyl sequence).
        let fraction = (0.05 + 0.618_033_988_7 * i as f64) % 0.9;
        let asker = stopper.clone();
        let thread = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(fraction));
            asker.request("bench");
        });
        let result = robot.driver.execute(&trajectory, &mut |_| Flow::Continue);
        thread.join().unwrap();
        match (result, robot.driver.inner().last_stop()) {
            (Err(_), Some(record)) if record.during_motion => latencies.push(record.latency),
            _ => finished_first += 1,
        }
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
}
