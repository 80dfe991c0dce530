//! Rerun recordings of runs on a robot: the options and where the file goes.

use std::path::{Path, PathBuf};

use anyhow::Context;
use drom_viewer::{Recorder, Sink};

#[derive(clap::Args, Clone, Debug, Default, PartialEq, Eq)]
pub struct ViewArgs {
    /// Write the rerun recording (scene, candidates, executed trajectories, frames) to
    /// this `.rrd` file; open it with `rerun FILE`.
    #[arg(long, value_name = "FILE", requires = "robot")]
    pub record: Option<PathBuf>,
    /// Stream to a rerun viewer as it runs: alone, one started from PATH
    /// (`pip install rerun-sdk==0.36.3`); with an address, the viewer listening there
    /// (`rerun+http://127.0.0.1:9876/proxy`).
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = "spawn",
        requires = "robot"
    )]
    pub viewer: Option<String>,
}

impl ViewArgs {
    /// The sinks asked for; `default_file` when no file was named.
    fn sinks(&self, default_file: Option<PathBuf>) -> Vec<Sink> {
        let mut sinks = Vec::new();
        if let Some(file) = self.record.clone().or(default_file) {
            sinks.push(Sink::File(file));
        }
        match self.viewer.as_deref() {
            None => {}
            Some("spawn") => sinks.push(Sink::Spawn),
            Some(url) => sinks.push(Sink::Connect(url.to_string())),
        }
        sinks
    }

    /// A recorder for the sinks asked for (`default_file` when no file was named); none
    /// when nothing was.
    pub fn open(
        &self,
        name: &str,
        default_file: Option<PathBuf>,
        quiet: bool,
    ) -> anyhow::Result<Option<Recorder>> {
        let sinks = self.sinks(default_file);
        if sinks.is_empty() {
            return Ok(None);
        }
        let recorder = Recorder::open(name, &sinks).context("opening the rerun recording")?;
        if !quiet {
            for sink in &sinks {
                match sink {
                    Sink::File(path) => eprintln!(
                        "recording to {} (open it with `rerun {}`)",
                        path.display(),
                        path.display()
                    ),
                    Sink::Spawn => eprintln!("streaming to a rerun viewer"),
                    Sink::Connect(url) => eprintln!("streaming to the rerun viewer at {url}"),
                }
            }
        }
        Ok(Some(recorder))
    }
}

/// Where a run's recording goes when none is named: beside its frames.
pub fn default_recording(home: &Path, slug: &str) -> PathBuf {
    home.join("recordings").join(format!("{slug}.rrd"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_named_file_wins_and_a_bare_viewer_flag_spawns_one() {
        let args = ViewArgs {
            record: Some(PathBuf::from("mine.rrd")),
            viewer: Some("spawn".to_string()),
        };
        assert_eq!(
            args.sinks(Some(PathBuf::from("default.rrd"))),
            vec![Sink::File(PathBuf::from("mine.rrd")), Sink::Spawn]
        );
        let args = ViewArgs {
            record: None,
            viewer: Some("rerun+http://10.0.0.2:9876/proxy".to_string()),
        };
        assert_eq!(
            args.sinks(None),
            vec![Sink::Connect(
                "rerun+http://10.0.0.2:9876/proxy".to_string()
            )]
        );
        assert!(ViewArgs::default().sinks(None).is_empty());
    }
}
