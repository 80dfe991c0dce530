//! `drom-fanuc-emulator`: an emulated FANUC controller's RMI on this machine, so that a
//! `robot.yaml` naming the `fanuc` driver can be tried before the arm is on the network.
//!
//! ```text
//! drom-fanuc-emulator --robot robots/crx25ia/robot.yaml --listen 127.0.0.1:16001
//! ```
//! then set the driver's `address: 127.0.0.1` (and `port:` if not 16001).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use drom_fanuc_emulator::{Emulator, Options};

#[derive(Parser)]
#[command(about = "An emulated FANUC controller's Remote Motion Interface (RMI) on loopback")]
struct Args {
    /// The robot.yaml whose URDF and home pose the emulated arm has.
    #[arg(long, default_value = "robots/crx25ia/robot.yaml")]
    robot: PathBuf,
    /// Where FRC_Connect is answered.
    #[arg(long, default_value = "127.0.0.1:16001")]
    listen: SocketAddr,
    /// Report J3 as the URDF does (no J2/J3 interaction).
    #[arg(long)]
    no_j23_coupling: bool,
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let spec = drom_core::robot::load_robot(&args.robot)?;
    let mut options = Options::for_robot(&spec);
    options.listen = args.listen;
    options.j23_coupling = !args.no_j23_coupling;
    let emulator = Emulator::start(&spec, options)?;
    eprintln!(
        "emulating {}'s RMI at {} (Ctrl-C to stop); packets are printed as they arrive",
        spec.id,
        emulator.address()
    );
    let mut shown = 0;
    loop {
        std::thread::sleep(Duration::from_millis(100));
        let packets = emulator.packets();
        for packet in &packets[shown..] {
            println!("{packet}");
        }
        shown = packets.len();
    }
}
