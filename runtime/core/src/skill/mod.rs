//! Skill folders: `skills/<id>/skill.yaml`, `demos/*.csv` (+ a `demos/<name>.yaml`
//! sidecar each), `utterances.txt`. `skills/README.md` documents every field.
//!
//! [`load_skills`] loads every folder it finds and returns what loaded beside what failed;
//! every failure names the file, the line and the field.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::plan::PlanItem;
use crate::robot::RobotSet;
use crate::semantics::Literal;
use crate::yaml_lines::parse_yaml;
use crate::{Error, Location, ObjectPose, Pose};

/// The id of a skill, the name of its folder (`pick_cube`).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SkillId(pub String);

impl fmt::Display for SkillId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(&self.0)
    }
}

/// How an object a skill acts on is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlotRole {
    /// The caller names it (`pick_cube("red")`).
    Parameter,
    /// The one object of its type in the scene (the drawer).
    Fixture,
}

/// An object a skill acts on; its pose is part of the skill's conditioning context.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSlot {
    /// The slot's name in `skill.yaml` (`object`, `target`, `drawer`).
    pub name: String,
    /// The object type it takes (`cube`).
    pub kind: String,
    /// Parameter or fixture.
    pub role: SlotRole,
}

/// A frame poses are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// The robot base frame.
    Base,
    /// The frame of the skill's object slot with this index.
    Object(usize),
}

/// Where the DMP basis centres sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BasisSpacing {
    /// Evenly spaced in time (log-spaced in phase): every part of the motion gets the
    /// same number of basis functions.
    Time,
    /// Evenly spaced in the phase variable `x`, literally as the paper's Appendix A
    /// words it; the later part of a motion then gets few basis functions.
    Phase,
}

/// DMP settings (paper, Appendix A).
#[derive(Debug, Clone, PartialEq)]
pub struct DmpSettings {
    /// Number of Gaussian basis functions, `N`.
    pub n_basis: usize,
    /// Spring gain `α_y`.
    pub alpha_y: f64,
    /// Damper gain `β_y` (`α_y / 4`: critically damped).
    pub beta_y: f64,
    /// Basis centre placement.
    pub basis_spacing: BasisSpacing,
    /// Integration step, seconds.
    pub dt_s: f64,
    /// Below this demonstrated start-to-goal span (metres) an axis's forcing term is not
    /// scaled by `(g - y0)`: scaling by a near-zero span amplifies noise without bound.
    pub min_scaling_span_m: f64,
}

/// The range object poses are drawn from during augmentation, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRange {
    /// `[min, max]` of x, metres.
    pub x: [f64; 2],
    /// `[min, max]` of y, metres.
    pub y: [f64; 2],
    /// `[min, max]` of z, metres.
    pub z: [f64; 2],
    /// `[min, max]` of yaw, radians.
    pub yaw_rad: [f64; 2],
    /// The object looks the same after this rotation about z (a cube: 90°), so keyframes
    /// follow the equivalent yaw nearest the demonstrated one.
    pub symmetry_rad: Option<f64>,
}

/// Where augmented trajectories start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartSettings {
    /// Position jitter around the demo's start, metres per axis (uniform in ±).
    pub jitter_m: f64,
    /// Orientation jitter around the demo's start, radians (uniform angle, random axis).
    pub jitter_rad: f64,
    /// If set, start positions are drawn from this box instead of around the demo's start.
    pub region: Option<crate::robot::Aabb>,
    /// The frame the demo's start is kept in: `Base`, or `Anchor` for skills that begin
    /// where the object is (opening a drawer starts at its handle, wherever it is).
    pub frame: StartFrame,
}

/// The frame a skill's start pose moves with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartFrame {
    /// The start stays where it was demonstrated (plus jitter).
    Base,
    /// The start moves with the anchor object (plus jitter).
    Anchor,
}

/// Augmentation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentationSettings {
    /// Trajectories per skill, `M`, shared equally among the demos.
    pub count: usize,
    /// The skill-wide range of each object slot, in slot order; `None` where every demo
    /// gives its own (see [`Demo::ranges`], which is always resolved).
    pub ranges: Vec<Option<PoseRange>>,
    /// Start-pose sampling.
    pub start: StartSettings,
    /// Draws allowed per trajectory before augmentation gives up on the skill.
    pub max_attempts: usize,
}

/// A few-shot example for the LLM planner (paper, Appendix B).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerExample {
    /// What the person asked.
    pub query: String,
    /// The reasoning shown before the plan.
    #[serde(default)]
    pub thinking: Option<String>,
    /// The expected plan.
    pub plan: Vec<PlanItem>,
}

/// A validated `skill.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillSpec {
    /// The skill's id (equal to its folder name).
    pub id: SkillId,
    /// The robot it runs on.
    pub robot: String,
    /// One sentence for people and for the planner prompt.
    pub description: String,
    /// Objects it acts on: parameters first, then fixtures, in the order declared.
    pub objects: Vec<ObjectSlot>,
    /// The frame the demo CSVs are written in.
    pub demo_frame: Frame,
    /// Keyframes (gripper switches, declared via-points, the goal) move with this frame.
    pub anchor: Frame,
    /// DMP settings.
    pub dmp: DmpSettings,
    /// Augmentation settings.
    pub augmentation: AugmentationSettings,
    /// Few-shot planner examples.
    pub planner_examples: Vec<PlannerExample>,
    /// Symbolic facts that must hold before the skill runs (empty: none checked).
    pub requires: Vec<Literal>,
    /// Facts the skill makes true (or, negated, false).
    pub effects: Vec<Literal>,
    /// How a simulator sets the world up for this skill on its own (`drom eval sim`, demo
    /// replay); absent for skills without a simulated robot.
    pub simulation: Option<SimulationSetup>,
    /// How the diffusion model samples this skill's trajectories.
    pub sampling: SamplingSettings,
    /// Where a skill that lets go of what it holds may put it; absent for the others.
    pub placement: Option<PlacementSettings>,
}

/// The `placement:` section of `skill.yaml`: the spots, in the anchor object's frame,
/// where the skill may let go of what it holds, so that a second object goes beside the
/// first instead of onto it. The demos let go at the first spot; a call at another spot
/// is planned with the anchor moved by the difference (the trajectory moves with its
/// anchor), and only where that stays within the anchor's augmentation range.
///
/// ```yaml
/// placement:
///   spots_m: [[0.07, 0.0], [0.005, 0.0]]   # (x, y) in the anchor's frame; the demos use the first
///   clearance_m: 0.06                      # taken where another object's centre is nearer
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementSettings {
    /// Release spots `(x, y)` in the anchor's frame, metres, in the order they are tried.
    pub spots_m: Vec<[f64; 2]>,
    /// A spot is taken when another object's centre is nearer to it than this, metres.
    pub clearance_m: f64,
}

/// The `sampling:` section of `skill.yaml`.
///
/// ```yaml
/// sampling:
///   temperature: 0.5   # scale of the starting noise: lower is more precise, less varied
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplingSettings {
    /// Scale of the diffusion sampler's starting noise, in `[0, 2]`; 1 by default. A skill
    /// that needs a precise grasp more than varied candidates samples better below 1.
    #[serde(default = "unit_temperature")]
    pub temperature: f64,
}

fn unit_temperature() -> f64 {
    1.0
}

impl Default for SamplingSettings {
    fn default() -> SamplingSettings {
        SamplingSettings {
            temperature: unit_temperature(),
        }
    }
}

/// The `simulation:` section of `skill.yaml`: the world a skill starts in when it is run
/// alone, beyond its objects (placed at their poses) and the trajectory's first pose.
///
/// ```yaml
/// simulation:
///   scene: drawer              # the simulator scene (robots/<robot>/robot.yaml lists them)
///   joints: {drawer_slide: 0.2} # articulated objects, e.g. an open drawer
///   held: cube                 # start with an object of this type in the hand
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSetup {
    /// The simulator scene.
    pub scene: String,
    /// Joint positions of articulated objects.
    #[serde(default)]
    pub joints: BTreeMap<String, f64>,
    /// The type of an object that starts grasped (not one of the skill's parameters).
    #[serde(default)]
    pub held: Option<String>,
}

impl SkillSpec {
    /// The skill's parameters (the objects a caller names).
    pub fn parameters(&self) -> impl Iterator<Item = &ObjectSlot> {
        self.objects
            .iter()
            .filter(|slot| slot.role == SlotRole::Parameter)
    }
}

/// One recorded sample of a demonstration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoSample {
    /// Time since the start of the recording, seconds.
    pub t_s: f64,
    /// TCP pose in the robot base frame.
    pub pose: Pose,
    /// Gripper command, `-1` open to `+1` closed.
    pub gripper: f64,
}

/// A loaded demonstration, in the robot base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// The file stem (`demo_0`).
    pub name: String,
    /// The CSV file.
    pub path: PathBuf,
    /// Samples, sign-continuous quaternions, strictly increasing time.
    pub samples: Vec<DemoSample>,
    /// The poses of the skill's objects at recording time, in slot order.
    pub objects: Vec<ObjectPose>,
    /// Extra keyframe times (seconds) that move with the anchor, beside gripper switches.
    pub via_s: Vec<f64>,
    /// Ranges for this demo's share of augmented samples, in slot order.
    pub ranges: Vec<PoseRange>,
}

/// A skill folder, loaded and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Skill {
    /// What `skill.yaml` says.
    pub spec: SkillSpec,
    /// Its demonstrations, sorted by file name.
    pub demos: Vec<Demo>,
    /// Example requests, from `utterances.txt`.
    pub utterances: Vec<String>,
    /// Requests near this skill that it must not take alone (out of scope, or needing
    /// other skills first), from the optional `counter_examples.txt`.
    pub counter_examples: Vec<String>,
    /// The folder.
    pub folder: PathBuf,
    /// SHA-256 of the folder's content.
    pub content_hash: String,
    /// SHA-256 of what its trajectories are made from: the folder without its wording
    /// ([`LANGUAGE_FILES`]) and without what only the planner reads ([`PLANNER_KEYS`],
    /// comments). A dataset or a checkpoint built from an equal motion hash is
    /// current; edited utterances only re-embed the skill's requests.
    pub motion_hash: String,
}

/// The files of a skill folder that hold only its wording for the router: changing them
/// changes neither its datasets nor what a checkpoint learned of it.
pub const LANGUAGE_FILES: [&str; 2] = ["utterances.txt", COUNTER_EXAMPLES_FILE];

/// The keys of `skill.yaml` only the planner reads: changing them changes no trajectory.
pub const PLANNER_KEYS: [&str; 3] = ["requires", "effects", "planner"];

/// `skill.yaml` as the motion sees it: without the [`PLANNER_KEYS`] blocks, comment lines
/// and blank lines.
pub fn motion_text(text: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        if !line.starts_with([' ', '\t', '-']) {
            skipping = PLANNER_KEYS.iter().any(|key| {
                line.strip_prefix(key)
                    .is_some_and(|rest| rest.starts_with(':'))
            });
        }
        if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The skill's motion hash: every file but the wording files and `skill.yaml`, and
/// `skill.yaml`'s [`motion_text`].
fn motion_hash(folder: &Path, skill_yaml: &str) -> Result<String, Error> {
    let mut skipped = LANGUAGE_FILES.to_vec();
    skipped.push("skill.yaml");
    let rest = crate::hash::hash_dir_except(folder, &skipped)?;
    let yaml = crate::hash::hash_bytes(motion_text(skill_yaml).as_bytes());
    Ok(crate::hash::hash_bytes(format!("{rest}|{yaml}").as_bytes()))
}

/// A folder that failed to load.
#[derive(Debug)]
pub struct SkillLoadError {
    /// The skill folder.
    pub folder: PathBuf,
    /// The first problem found in it.
    pub error: Error,
}

/// What a scan of `skills/` found: skills that loaded and folders that did not.
#[derive(Debug, Default)]
pub struct SkillSet {
    /// Valid skills, sorted by id.
    pub skills: Vec<Skill>,
    /// Invalid folders.
    pub errors: Vec<SkillLoadError>,
}

impl SkillSet {
    /// The skill with this id.
    pub fn get(&self, id: &str) -> Option<&Skill> {
        self.skills.iter().find(|skill| skill.spec.id.0 == id)
    }
}

/// Quaternions in demos further than this from unit norm are rejected.
const DEMO_UNIT_TOLERANCE: f64 = 1e-3;
/// DMP fitting needs a few samples per segment; fewer rows cannot be a demonstration.
pub const MIN_DEMO_ROWS: usize = 10;
const CSV_HEADER: [&str; 9] = ["t", "px", "py", "pz", "qx", "qy", "qz", "qw", "g"];

/// Loads every folder below `dir` that holds a `skill.yaml`, checking each skill's robot
/// against `robots`.
pub fn load_skills(dir: &Path, robots: &RobotSet) -> SkillSet {
    let mut set = SkillSet::default();
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) => {
            set.errors.push(SkillLoadError {
                folder: dir.to_path_buf(),
                error: Error::io(dir, "cannot list skills", e),
            });
            return set;
        }
    };
    let mut folders: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    folders.sort();
    for folder in folders {
        let hidden = folder
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if hidden {
            continue;
        }
        match load_skill(&folder, robots) {
            Ok(skill) => set.skills.push(skill),
            Err(error) => set.errors.push(SkillLoadError { folder, error }),
        }
    }
    set.skills.sort_by(|a, b| a.spec.id.cmp(&b.spec.id));
    set
}

/// Loads one skill folder.
pub fn load_skill(folder: &Path, robots: &RobotSet) -> Result<Skill, Error> {
    let yaml_path = folder.join("skill.yaml");
    let text =
        std::fs::read_to_string(&yaml_path).map_err(|e| Error::io(&yaml_path, "cannot read", e))?;
    let file: SkillFile = parse_yaml(&yaml_path, &text)?;
    let spec = validate_spec(folder, &yaml_path, &text, file, robots)?;
    let demos = load_demos(folder, &spec)?;
    let utterances = load_utterances(&folder.join("utterances.txt"))?;
    let counter_examples = load_counter_examples(&folder.join(COUNTER_EXAMPLES_FILE))?;
    let content_hash = crate::hash::hash_dir(folder)?;
    let motion_hash = motion_hash(folder, &text)?;
    Ok(Skill {
        spec,
        demos,
        utterances,
        counter_examples,
        folder: folder.to_path_buf(),
        content_hash,
        motion_hash,
    })
}

/// The optional file of requests a skill must not take alone.
pub const COUNTER_EXAMPLES_FILE: &str = "counter_examples.txt";

/// Fewest utterances a skill may have: the router keeps some as examples and holds the
/// others back to calibrate its conformal threshold, so one is not enough.
pub const MIN_UTTERANCES: usize = 2;

/// Reads `utterances.txt`: one request per line; blank lines and `#` comments skipped.
pub fn load_utterances(path: &Path) -> Result<Vec<String>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let utterances = request_lines(&text);
    if utterances.len() < MIN_UTTERANCES {
        return Err(Error::invalid(
            Location::file(path),
            format!(
                "at least {MIN_UTTERANCES} utterances, one request per line (the router calibrates on some of them)"
            ),
            utterances.len().to_string(),
        ));
    }
    Ok(utterances)
}

/// Reads `counter_examples.txt` as `utterances.txt` is read; a missing file is none.
pub fn load_counter_examples(path: &Path) -> Result<Vec<String>, Error> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(request_lines(&text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(Error::io(path, "cannot read", e)),
    }
}

fn request_lines(text: &str) -> Vec<String> {
    text.lines()
        .map(str::trim)
        .filter(|line| !line.is_empty() && !line.starts_with('#'))
        .map(str::to_owned)
        .collect()
}

// ---------------------------------------------------------------------------------------

mod demo;
mod file;
mod validate;

use demo::load_demos;
pub use demo::{load_demo, read_demo_csv};
use file::*;
use validate::validate_spec;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{Aabb, RobotSpec};

    const SKILL_YAML: &str = "id: probe
robot: bot
description: a test skill
parameters:
  - {name: object, type: cube}
augmentation:
  count: 8
  objects:
    object:
      x: [0.3, 0.4]
      y: [-0.1, 0.1]
      z: [0.0, 0.0]
      yaw_deg: [0, 90]
";

    fn robots() -> RobotSet {
        let workspace = Aabb {
            min: [-1.0; 3],
            max: [1.0; 3],
        };
        RobotSet {
            robots: vec![RobotSpec {
                id: "bot".into(),
                description: String::new(),
                workspace,
                home: Pose::identity(),
                kinematics: None,
                limits: crate::robot::MotionLimits::default(),
                driver: None,
                perception: None,
                path: PathBuf::new(),
            }],
            errors: vec![],
        }
    }

    fn demo_csv(n_rows: usize) -> String {
        let mut csv = String::from("t,px,py,pz,qx,qy,qz,qw,g\n");
        for k in 0..n_rows {
            let g = if k < n_rows / 2 { -1 } else { 1 };
            csv.push_str(&format!(
                "{:.4},{:.4},0.0,0.2,1.0,0.0,0.0,0.0,{g}\n",
                k as f64 / 30.0,
                0.3 + 0.005 * k as f64
            ));
        }
        csv
    }

    /// Writes a valid skill folder `probe` into `root`, then lets `edit` break it.
    fn write_skill(root: &Path, edit: impl FnOnce(&Path)) -> PathBuf {
        let dir = root.join("probe");
        std::fs::create_dir_all(dir.join("demos")).unwrap();
        std::fs::write(dir.join("skill.yaml"), SKILL_YAML).unwrap();
        std::fs::write(dir.join("demos/demo_0.csv"), demo_csv(12)).unwrap();
        std::fs::write(
            dir.join("demos/demo_0.yaml"),
            "objects:\n  object: {x: 0.35, y: 0.0, z: 0.0, yaw_deg: 10}\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("utterances.txt"),
            "# comment\npick it up\n\ngrab the cube\n",
        )
        .unwrap();
        edit(&dir);
        dir
    }

    fn replace(path: &Path, from: &str, to: &str) {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(text.contains(from), "fixture has no `{from}`");
        std::fs::write(path, text.replacen(from, to, 1)).unwrap();
    }

    /// Breaks the fixture with `edit` and checks the error names `file`, `line`, a field
    /// containing `field`, and says `what`.
    fn check(
        edit: impl FnOnce(&Path),
        file: &str,
        line: Option<usize>,
        field: Option<&str>,
        what: &str,
    ) {
        let root = tempfile::tempdir().unwrap();
        let dir = write_skill(root.path(), edit);
        let error = load_skill(&dir, &robots()).expect_err("the broken folder must not load");
        let location = error.location();
        let text = error.to_string();
        assert!(
            location.path.ends_with(file),
            "{text}: expected file {file}"
        );
        assert_eq!(location.line, line, "{text}: line");
        match field {
            Some(field) => assert!(
                location.field.as_deref().is_some_and(|f| f.contains(field)),
                "{text}: expected field {field}"
            ),
            None => assert_eq!(location.field, None, "{text}"),
        }
        assert!(text.contains(what), "`{text}` should say `{what}`");
    }

    #[test]
    fn counter_examples_are_read_like_utterances() {
        let root = tempfile::tempdir().unwrap();
        let dir = write_skill(root.path(), |d| {
            std::fs::write(
                d.join(COUNTER_EXAMPLES_FILE),
                "# not this skill\nthrow the cube\n\n  crush the cube  \n",
            )
            .unwrap()
        });
        let skill = load_skill(&dir, &robots()).unwrap();
        assert_eq!(
            skill.counter_examples,
            vec!["throw the cube", "crush the cube"]
        );
    }

    #[test]
    fn valid_fixture_loads() {
        let root = tempfile::tempdir().unwrap();
        let dir = write_skill(root.path(), |_| {});
        let skill = load_skill(&dir, &robots()).unwrap();
        assert_eq!(skill.spec.id.0, "probe");
        assert_eq!(skill.spec.anchor, Frame::Object(0));
        assert_eq!(skill.demos[0].samples.len(), 12);
        assert_eq!(skill.utterances, vec!["pick it up", "grab the cube"]);
        assert!(skill.counter_examples.is_empty(), "the file is optional");
        assert_eq!(skill.spec.dmp.n_basis, 200);
        assert!((skill.spec.dmp.beta_y - 6.25).abs() < 1e-12);
        // Sign-continuity is restored on load: the fixture's w = 0 quaternions stay put,
        // a flipped one would be negated.
        assert!(
            skill.demos[0]
                .samples
                .iter()
                .all(|s| s.pose.quat_xyzw()[0] > 0.99)
        );
    }

    #[test]
    fn skill_yaml_errors_name_line_and_field() {
        let append = |d: &Path, extra: &str| {
            let path = d.join("skill.yaml");
            let text = std::fs::read_to_string(&path).unwrap();
            std::fs::write(&path, format!("{text}{extra}")).unwrap();
        };
        check(
            |d| {
                append(
                    d,
                    "requires: [hand_empty]\neffects: [\"on(?held, object)\"]\n",
                )
            },
            "skill.yaml",
            Some(15),
            Some("effects[0]"),
            "`?held` appears in no positive `requires` literal",
        );
        check(
            |d| append(d, "requires: [not on(_, object)]\n"),
            "skill.yaml",
            Some(14),
            Some("requires[0]"),
            "quote a literal with commas",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "description: a test skill\n", ""),
            "skill.yaml",
            Some(1),
            Some("description"),
            "missing field",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "count: 8", "count: 8\n  colour: red"),
            "skill.yaml",
            Some(8),
            Some("colour"),
            "unknown field",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "count: 8", "count: many"),
            "skill.yaml",
            Some(7),
            Some("count"),
            "invalid type",
        );
        // Numbers that would exhaust memory or time are refused with their bound.
        check(
            |d| replace(&d.join("skill.yaml"), "count: 8", "count: 3000000000"),
            "skill.yaml",
            Some(7),
            Some("count"),
            "1 to 100000 trajectories",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "count: 8",
                    "count: 8\n  max_attempts: 1000000000000",
                )
            },
            "skill.yaml",
            Some(8),
            Some("max_attempts"),
            "1 to 10000 draws",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "augmentation:",
                    "dmp:\n  dt_s: 0.000000001\naugmentation:",
                )
            },
            "skill.yaml",
            Some(7),
            Some("dt_s"),
            "0.0001 to 0.05 s",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "augmentation:",
                    "dmp:\n  n_basis: 1000000\naugmentation:",
                )
            },
            "skill.yaml",
            Some(7),
            Some("n_basis"),
            "2 to 2000 basis functions",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "x: [0.3, 0.4]", "x: [0.4, 0.3]"),
            "skill.yaml",
            Some(10),
            Some("augmentation.objects.object.x"),
            "min <= max",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "yaw_deg: [0, 90]\n",
                    "yaw_deg: [0, 90]\nsampling:\n  temperature: 3.5\n",
                )
            },
            "skill.yaml",
            Some(15),
            Some("sampling.temperature"),
            "in [0, 2]",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "yaw_deg: [0, 90]\n",
                    "yaw_deg: [0, 90]\nplacement:\n  spots_m: [[0.0, 0.0]]\n  clearance_m: -0.1\n",
                )
            },
            "skill.yaml",
            Some(16),
            Some("placement.clearance_m"),
            "a positive clearance",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "yaw_deg: [0, 90]\n",
                    "yaw_deg: [0, 90]\nplacement:\n  spots_m: []\n  clearance_m: 0.05\n",
                )
            },
            "skill.yaml",
            Some(15),
            Some("placement.spots_m"),
            "at least one spot",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "robot: bot", "robot: r2d2"),
            "skill.yaml",
            Some(2),
            Some("robot"),
            "r2d2",
        );
        check(
            |d| replace(&d.join("skill.yaml"), "    object:\n", "    cube:\n"),
            "skill.yaml",
            Some(9),
            Some("cube"),
            "declared object",
        );
        check(
            |d| {
                replace(
                    &d.join("skill.yaml"),
                    "yaw_deg: [0, 90]\n",
                    "yaw_deg: [0, 90]\nsimulation:\n  scene: cubes\n  hold: cube\n",
                )
            },
            "skill.yaml",
            Some(16),
            Some("hold"),
            "unknown field",
        );
    }

    #[test]
    fn demo_errors_name_line_and_column() {
        let demo = |from: &'static str, to: &'static str| {
            move |d: &Path| replace(&d.join("demos/demo_0.csv"), from, to)
        };
        // The third data row sits on line 4.
        check(
            demo("0.0667,0.3100", "0.0667,NaN"),
            "demo_0.csv",
            Some(4),
            Some("px"),
            "finite",
        );
        check(
            demo("0.0667,0.3100", "0.0667,abc"),
            "demo_0.csv",
            Some(4),
            Some("px"),
            "`abc`",
        );
        check(
            demo("0.0667,0.3100,0.0,0.2,1.0", "0.0667,0.3100,0.0,0.2,0.5"),
            "demo_0.csv",
            Some(4),
            Some("qx,qy,qz,qw"),
            "unit quaternion",
        );
        check(
            demo("0.0667,0.3100,0.0,0.2,1.0", "0.0667,0.3100,0.0,0.2,0.0"),
            "demo_0.csv",
            Some(4),
            Some("qx,qy,qz,qw"),
            "norm 0.000000",
        );
        check(
            demo("t,px", "time,px"),
            "demo_0.csv",
            Some(1),
            Some("header"),
            "t,px,py",
        );
        check(
            |d| std::fs::write(d.join("demos/demo_0.csv"), demo_csv(9)).unwrap(),
            "demo_0.csv",
            None,
            None,
            "at least 10 rows",
        );
        check(
            |d| std::fs::remove_file(d.join("demos/demo_0.csv")).unwrap(),
            "demos",
            None,
            None,
            "at least one demonstration",
        );
        check(
            |d| std::fs::write(d.join("demos/demo_0.yaml"), "objects: {}\n").unwrap(),
            "demo_0.yaml",
            Some(1),
            Some("objects.object"),
            "recorded pose",
        );
        check(
            |d| std::fs::remove_file(d.join("demos/demo_0.yaml")).unwrap(),
            "demo_0.yaml",
            None,
            None,
            "sidecar",
        );
    }

    #[test]
    fn utterance_errors_name_the_file() {
        check(
            |d| std::fs::write(d.join("utterances.txt"), "# only a comment\n\n").unwrap(),
            "utterances.txt",
            None,
            None,
            "at least 2 utterances",
        );
        check(
            |d| std::fs::write(d.join("utterances.txt"), "pick up the cube\n").unwrap(),
            "utterances.txt",
            None,
            None,
            "found 1",
        );
        check(
            |d| std::fs::remove_file(d.join("utterances.txt")).unwrap(),
            "utterances.txt",
            None,
            None,
            "cannot read",
        );
    }

    #[test]
    fn a_broken_folder_does_not_take_the_others_down() {
        let root = tempfile::tempdir().unwrap();
        write_skill(root.path(), |_| {});
        let broken = root.path().join("broken");
        std::fs::create_dir_all(&broken).unwrap();
        std::fs::write(broken.join("skill.yaml"), "id: broken\nrobot: bot\n").unwrap();
        let set = load_skills(root.path(), &robots());
        assert_eq!(set.skills.len(), 1);
        assert_eq!(set.errors.len(), 1);
        assert!(set.errors[0].folder.ends_with("broken"));
    }
}
