//! The file formats of a skill folder as serde reads them: unknown keys and wrong types
//! are rejected with a line number.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::robot::BoxFile;

use super::*;

// The file formats. serde rejects unknown keys and wrong types with a line number.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SkillFile {
    pub(super) id: String,
    pub(super) robot: String,
    pub(super) description: String,
    #[serde(default)]
    pub(super) parameters: Vec<SlotFile>,
    #[serde(default)]
    pub(super) fixtures: Vec<SlotFile>,
    #[serde(default)]
    pub(super) demo_frame: Option<String>,
    #[serde(default)]
    pub(super) anchor: Option<String>,
    #[serde(default)]
    pub(super) dmp: DmpFile,
    #[serde(default)]
    pub(super) augmentation: AugmentationFile,
    #[serde(default)]
    pub(super) planner: PlannerFile,
    #[serde(default)]
    pub(super) requires: Vec<String>,
    #[serde(default)]
    pub(super) effects: Vec<String>,
    #[serde(default)]
    pub(super) simulation: Option<SimulationSetup>,
    #[serde(default)]
    pub(super) sampling: SamplingSettings,
    #[serde(default)]
    pub(super) placement: Option<PlacementSettings>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SlotFile {
    pub(super) name: String,
    #[serde(rename = "type")]
    pub(super) kind: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct DmpFile {
    pub(super) n_basis: usize,
    pub(super) alpha_y: f64,
    pub(super) beta_y: Option<f64>,
    pub(super) basis_spacing: BasisSpacing,
    pub(super) dt_s: f64,
    pub(super) min_scaling_span_m: f64,
}

impl Default for DmpFile {
    fn default() -> Self {
        DmpFile {
            n_basis: 200,
            alpha_y: 25.0,
            beta_y: None,
            basis_spacing: BasisSpacing::Time,
            dt_s: 0.001,
            min_scaling_span_m: 0.02,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct AugmentationFile {
    pub(super) count: usize,
    pub(super) objects: BTreeMap<String, RangeFile>,
    pub(super) start: StartFile,
    pub(super) max_attempts: usize,
}

impl Default for AugmentationFile {
    fn default() -> Self {
        AugmentationFile {
            count: 300,
            objects: BTreeMap::new(),
            start: StartFile::default(),
            max_attempts: 50,
        }
    }
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RangeFile {
    pub(super) x: [f64; 2],
    pub(super) y: [f64; 2],
    pub(super) z: [f64; 2],
    pub(super) yaw_deg: [f64; 2],
    #[serde(default)]
    pub(super) symmetry_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct StartFile {
    pub(super) jitter_m: f64,
    pub(super) jitter_deg: f64,
    pub(super) region: Option<BoxFile>,
    pub(super) frame: StartFrame,
}

impl Default for StartFile {
    fn default() -> Self {
        StartFile {
            jitter_m: 0.02,
            jitter_deg: 5.0,
            region: None,
            frame: StartFrame::Base,
        }
    }
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct PlannerFile {
    #[serde(default)]
    pub(super) examples: Vec<PlannerExample>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct DemoSidecarFile {
    #[serde(default)]
    pub(super) objects: BTreeMap<String, ObjectPoseFile>,
    #[serde(default)]
    pub(super) via_s: Vec<f64>,
    #[serde(default)]
    pub(super) ranges: BTreeMap<String, RangeFile>,
    /// Free text for people; accepted so that it is not an unknown key, never read.
    #[serde(default, rename = "note")]
    pub(super) _note: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObjectPoseFile {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
    pub(super) yaw_deg: f64,
}
