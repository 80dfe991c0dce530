//! Skill folders: `skills/<id>/skill.yaml`, `demos/*.csv` (+ a `demos/<name>.yaml`
//! sidecar each), `utterances.txt`. `skills/README.md` documents every field.
//!
//! [`load_skills`] loads every folder it finds and returns what loaded beside what failed;
//! every failure names the file, the line and the field.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::DeserializeOwned;

use crate::plan::PlanItem;
use crate::robot::{BoxFile, RobotSet, check_box};
use crate::semantics::Literal;
use crate::yaml_lines::{Step, check_range, field_location, line_of};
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
    Ok(Skill {
        spec,
        demos,
        utterances,
        counter_examples,
        folder: folder.to_path_buf(),
        content_hash,
    })
}

/// The optional file of requests a skill must not take alone.
pub const COUNTER_EXAMPLES_FILE: &str = "counter_examples.txt";

/// Reads `utterances.txt`: one request per line; blank lines and `#` comments skipped.
pub fn load_utterances(path: &Path) -> Result<Vec<String>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let utterances = request_lines(&text);
    if utterances.is_empty() {
        return Err(Error::invalid(
            Location::file(path),
            "at least one utterance (one request per line)",
            "none",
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
// The file formats. serde rejects unknown keys and wrong types with a line number.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SkillFile {
    id: String,
    robot: String,
    description: String,
    #[serde(default)]
    parameters: Vec<SlotFile>,
    #[serde(default)]
    fixtures: Vec<SlotFile>,
    #[serde(default)]
    demo_frame: Option<String>,
    #[serde(default)]
    anchor: Option<String>,
    #[serde(default)]
    dmp: DmpFile,
    #[serde(default)]
    augmentation: AugmentationFile,
    #[serde(default)]
    planner: PlannerFile,
    #[serde(default)]
    requires: Vec<String>,
    #[serde(default)]
    effects: Vec<String>,
    #[serde(default)]
    simulation: Option<SimulationSetup>,
    #[serde(default)]
    sampling: SamplingSettings,
    #[serde(default)]
    placement: Option<PlacementSettings>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SlotFile {
    name: String,
    #[serde(rename = "type")]
    kind: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct DmpFile {
    n_basis: usize,
    alpha_y: f64,
    beta_y: Option<f64>,
    basis_spacing: BasisSpacing,
    dt_s: f64,
    min_scaling_span_m: f64,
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
struct AugmentationFile {
    count: usize,
    objects: BTreeMap<String, RangeFile>,
    start: StartFile,
    max_attempts: usize,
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
struct RangeFile {
    x: [f64; 2],
    y: [f64; 2],
    z: [f64; 2],
    yaw_deg: [f64; 2],
    #[serde(default)]
    symmetry_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct StartFile {
    jitter_m: f64,
    jitter_deg: f64,
    region: Option<BoxFile>,
    frame: StartFrame,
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
struct PlannerFile {
    #[serde(default)]
    examples: Vec<PlannerExample>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct DemoSidecarFile {
    #[serde(default)]
    objects: BTreeMap<String, ObjectPoseFile>,
    #[serde(default)]
    via_s: Vec<f64>,
    #[serde(default)]
    ranges: BTreeMap<String, RangeFile>,
    /// Free text for people; accepted so that it is not an unknown key, never read.
    #[serde(default, rename = "note")]
    _note: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectPoseFile {
    x: f64,
    y: f64,
    z: f64,
    yaw_deg: f64,
}

/// Parses YAML into `T`, turning serde's error into one that names file, line and field.
pub(crate) fn parse_yaml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, Error> {
    serde_yaml::from_str(text).map_err(|e| {
        let line = e.location().map(|l| l.line());
        let message = e.to_string();
        // serde_yaml prefixes the key path ("augmentation.count: invalid type ..."); keep
        // it as the field and drop the trailing position it appends.
        let message = message
            .split(" at line ")
            .next()
            .unwrap_or(&message)
            .to_string();
        let (field, what) = match message.split_once(": ") {
            Some((field, what)) if !field.contains(' ') => {
                (Some(field.to_string()), what.to_string())
            }
            _ => (None, message.clone()),
        };
        let field = match (field, unknown_field_name(&message)) {
            (Some(prefix), Some(name)) => Some(format!("{prefix}.{name}")),
            (prefix, name) => prefix.or(name),
        };
        Error::Parse {
            location: Location {
                path: path.to_path_buf(),
                line,
                field,
            },
            message: what,
        }
    })
}

fn unknown_field_name(message: &str) -> Option<String> {
    let rest = message
        .split("unknown field `")
        .nth(1)
        .or_else(|| message.split("missing field `").nth(1))?;
    Some(rest.split('`').next()?.to_string())
}

fn check_positive(
    location: impl FnOnce() -> Location,
    value: f64,
    expected: &str,
) -> Result<(), Error> {
    if !value.is_finite() || value <= 0.0 {
        return Err(Error::invalid(location(), expected, value.to_string()));
    }
    Ok(())
}

fn validate_spec(
    folder: &Path,
    path: &Path,
    text: &str,
    file: SkillFile,
    robots: &RobotSet,
) -> Result<SkillSpec, Error> {
    let at = |field: &str| field_location(path, text, &[], field);
    let folder_name = folder
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if file.id != folder_name {
        return Err(Error::invalid(
            at("id"),
            format!("the folder name `{folder_name}`"),
            format!("`{}`", file.id),
        ));
    }
    if robots.get(&file.robot).is_none() {
        let known: Vec<&str> = robots.robots.iter().map(|r| r.id.as_str()).collect();
        return Err(Error::invalid(
            at("robot"),
            format!("one of the robots in robots/ ({})", known.join(", ")),
            format!("`{}`", file.robot),
        ));
    }
    if file.description.trim().is_empty() {
        return Err(Error::invalid(
            at("description"),
            "a sentence describing the skill",
            "an empty string",
        ));
    }

    let mut objects = Vec::new();
    for (role, key, slots) in [
        (SlotRole::Parameter, "parameters", &file.parameters),
        (SlotRole::Fixture, "fixtures", &file.fixtures),
    ] {
        for (idx, slot) in slots.iter().enumerate() {
            if objects.iter().any(|o: &ObjectSlot| o.name == slot.name) || slot.name == "base" {
                let location =
                    field_location(path, text, &[Step::Key(key), Step::Index(idx)], "name");
                return Err(Error::invalid(
                    location,
                    "a unique object name other than `base`",
                    format!("`{}`", slot.name),
                ));
            }
            objects.push(ObjectSlot {
                name: slot.name.clone(),
                kind: slot.kind.clone(),
                role,
            });
        }
    }
    let frame_of = |field: &str, name: &str| -> Result<Frame, Error> {
        if name == "base" {
            return Ok(Frame::Base);
        }
        match objects.iter().position(|o| o.name == name) {
            Some(idx) => Ok(Frame::Object(idx)),
            None => {
                let names: Vec<&str> = std::iter::once("base")
                    .chain(objects.iter().map(|o| o.name.as_str()))
                    .collect();
                Err(Error::invalid(
                    at(field),
                    format!("`base` or a declared object ({})", names.join(", ")),
                    format!("`{name}`"),
                ))
            }
        }
    };
    let demo_frame = frame_of("demo_frame", file.demo_frame.as_deref().unwrap_or("base"))?;
    let default_anchor = if objects.is_empty() {
        "base"
    } else {
        objects[0].name.as_str()
    };
    let anchor = frame_of("anchor", file.anchor.as_deref().unwrap_or(default_anchor))?;

    let dmp_at = |field: &str| field_location(path, text, &[Step::Key("dmp")], field);
    let d = &file.dmp;
    if d.n_basis < 2 {
        return Err(Error::invalid(
            dmp_at("n_basis"),
            "at least 2 basis functions",
            d.n_basis.to_string(),
        ));
    }
    check_positive(|| dmp_at("alpha_y"), d.alpha_y, "a positive gain")?;
    let beta_y = d.beta_y.unwrap_or(d.alpha_y / 4.0);
    check_positive(|| dmp_at("beta_y"), beta_y, "a positive gain")?;
    check_positive(
        || dmp_at("dt_s"),
        d.dt_s,
        "a positive integration step in seconds",
    )?;
    if d.dt_s > 0.05 {
        return Err(Error::invalid(
            dmp_at("dt_s"),
            "an integration step of at most 0.05 s",
            d.dt_s.to_string(),
        ));
    }
    check_positive(
        || dmp_at("min_scaling_span_m"),
        d.min_scaling_span_m,
        "a positive span in metres",
    )?;
    let dmp = DmpSettings {
        n_basis: d.n_basis,
        alpha_y: d.alpha_y,
        beta_y,
        basis_spacing: d.basis_spacing,
        dt_s: d.dt_s,
        min_scaling_span_m: d.min_scaling_span_m,
    };

    let aug = &file.augmentation;
    let aug_at = |field: &str| field_location(path, text, &[Step::Key("augmentation")], field);
    if aug.count == 0 {
        return Err(Error::invalid(
            aug_at("count"),
            "a positive number of trajectories",
            "0",
        ));
    }
    if aug.max_attempts == 0 {
        return Err(Error::invalid(
            aug_at("max_attempts"),
            "a positive number of draws",
            "0",
        ));
    }
    let ranges_at = [Step::Key("augmentation"), Step::Key("objects")];
    let skill_ranges = resolve_ranges(path, text, &ranges_at, &aug.objects, &objects)?;
    let start_at = [Step::Key("augmentation"), Step::Key("start")];
    if !(aug.start.jitter_m.is_finite() && aug.start.jitter_m >= 0.0) {
        return Err(Error::invalid(
            field_location(path, text, &start_at, "jitter_m"),
            "a jitter of 0 m or more",
            aug.start.jitter_m.to_string(),
        ));
    }
    if !(aug.start.jitter_deg.is_finite() && aug.start.jitter_deg >= 0.0) {
        return Err(Error::invalid(
            field_location(path, text, &start_at, "jitter_deg"),
            "a jitter of 0° or more",
            aug.start.jitter_deg.to_string(),
        ));
    }
    if aug.start.frame == StartFrame::Anchor
        && (anchor == Frame::Base || aug.start.region.is_some())
    {
        let found = if anchor == Frame::Base {
            "a skill anchored to `base`"
        } else {
            "a start `region` as well"
        };
        return Err(Error::invalid(
            field_location(path, text, &start_at, "frame"),
            "`anchor` only with an object anchor and no start `region`",
            found,
        ));
    }
    let region = match &aug.start.region {
        Some(region) => Some(check_box(
            path,
            text,
            &[
                Step::Key("augmentation"),
                Step::Key("start"),
                Step::Key("region"),
            ],
            region,
        )?),
        None => None,
    };
    // Slots without a skill-wide range must get one from every demo; checked per demo.
    let ranges = objects
        .iter()
        .map(|slot| skill_ranges.get(&slot.name).copied())
        .collect();
    let augmentation = AugmentationSettings {
        count: aug.count,
        ranges,
        start: StartSettings {
            jitter_m: aug.start.jitter_m,
            jitter_rad: aug.start.jitter_deg.to_radians(),
            region,
            frame: aug.start.frame,
        },
        max_attempts: aug.max_attempts,
    };
    let slot_names: Vec<&str> = objects.iter().map(|slot| slot.name.as_str()).collect();
    let parse_literals = |field: &str, texts: &[String]| -> Result<Vec<Literal>, Error> {
        texts
            .iter()
            .enumerate()
            .map(|(index, literal)| {
                Literal::parse(literal, &slot_names).map_err(|why| {
                    Error::invalid(
                        Location::at(
                            path,
                            field_location(path, text, &[], field).line,
                            format!("{field}[{index}]"),
                        ),
                        format!(
                            "a literal `name`, `name(slot)` or `not ...` over the slots ({})",
                            slot_names.join(", ")
                        ),
                        why,
                    )
                })
            })
            .collect()
    };
    let temperature = file.sampling.temperature;
    if !(0.0..=2.0).contains(&temperature) {
        return Err(Error::invalid(
            field_location(path, text, &[Step::Key("sampling")], "temperature"),
            "a sampling temperature in [0, 2]",
            temperature.to_string(),
        ));
    }
    if let Some(placement) = &file.placement {
        let placement_at =
            |field: &str| field_location(path, text, &[Step::Key("placement")], field);
        if anchor == Frame::Base {
            return Err(Error::invalid(
                at("placement"),
                "placement spots in an object's frame: an `anchor` object (or a first object)",
                "spots with the anchor at `base`",
            ));
        }
        if placement.spots_m.is_empty() {
            return Err(Error::invalid(
                placement_at("spots_m"),
                "at least one spot",
                "an empty list",
            ));
        }
        if let Some(spot) = placement
            .spots_m
            .iter()
            .find(|spot| !spot.iter().all(|v| v.is_finite()))
        {
            return Err(Error::invalid(
                placement_at("spots_m"),
                "finite (x, y) spots in metres",
                format!("{spot:?}"),
            ));
        }
        check_positive(
            || placement_at("clearance_m"),
            placement.clearance_m,
            "a positive clearance in metres",
        )?;
    }
    let requires = parse_literals("requires", &file.requires)?;
    let effects = parse_literals("effects", &file.effects)?;
    let spec = SkillSpec {
        id: SkillId(file.id),
        robot: file.robot,
        description: file.description,
        objects,
        demo_frame,
        anchor,
        dmp,
        augmentation,
        planner_examples: file.planner.examples,
        requires,
        effects,
        simulation: file.simulation,
        sampling: file.sampling,
        placement: file.placement,
    };
    Ok(spec)
}

fn resolve_ranges(
    path: &Path,
    text: &str,
    at: &[Step<'_>],
    ranges: &BTreeMap<String, RangeFile>,
    objects: &[ObjectSlot],
) -> Result<BTreeMap<String, PoseRange>, Error> {
    let mut out = BTreeMap::new();
    for (name, range) in ranges {
        if !objects.iter().any(|o| &o.name == name) {
            let names: Vec<&str> = objects.iter().map(|o| o.name.as_str()).collect();
            return Err(Error::invalid(
                field_location(path, text, at, name),
                format!("a declared object ({})", names.join(", ")),
                format!("`{name}`"),
            ));
        }
        let mut here = at.to_vec();
        here.push(Step::Key(name));
        for (axis, value) in [
            ("x", range.x),
            ("y", range.y),
            ("z", range.z),
            ("yaw_deg", range.yaw_deg),
        ] {
            check_range(path, text, &here, axis, value)?;
        }
        if let Some(symmetry) = range.symmetry_deg {
            check_positive(
                || field_location(path, text, &here, "symmetry_deg"),
                symmetry,
                "a positive angle in degrees",
            )?;
        }
        out.insert(
            name.clone(),
            PoseRange {
                x: range.x,
                y: range.y,
                z: range.z,
                yaw_rad: range.yaw_deg.map(f64::to_radians),
                symmetry_rad: range.symmetry_deg.map(f64::to_radians),
            },
        );
    }
    Ok(out)
}

fn load_demos(folder: &Path, spec: &SkillSpec) -> Result<Vec<Demo>, Error> {
    let demo_dir = folder.join("demos");
    let entries =
        std::fs::read_dir(&demo_dir).map_err(|e| Error::io(&demo_dir, "cannot list demos", e))?;
    let mut csvs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    csvs.sort();
    if csvs.is_empty() {
        return Err(Error::invalid(
            Location::file(&demo_dir),
            "at least one demonstration (demos/*.csv)",
            "none",
        ));
    }
    csvs.iter().map(|csv| load_demo(csv, spec)).collect()
}

/// Loads one demo CSV and its sidecar `<name>.yaml`, expressing it in the base frame.
pub fn load_demo(csv_path: &Path, spec: &SkillSpec) -> Result<Demo, Error> {
    let name = csv_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let sidecar_path = csv_path.with_extension("yaml");
    let (sidecar, sidecar_text) = if sidecar_path.exists() {
        let text = std::fs::read_to_string(&sidecar_path)
            .map_err(|e| Error::io(&sidecar_path, "cannot read", e))?;
        (parse_yaml::<DemoSidecarFile>(&sidecar_path, &text)?, text)
    } else if spec.objects.is_empty() {
        (DemoSidecarFile::default(), String::new())
    } else {
        let names: Vec<&str> = spec.objects.iter().map(|o| o.name.as_str()).collect();
        return Err(Error::invalid(
            Location::file(&sidecar_path),
            format!(
                "a sidecar recording the poses of {} at recording time",
                names.join(", ")
            ),
            "no such file",
        ));
    };

    let mut objects = Vec::with_capacity(spec.objects.len());
    for slot in &spec.objects {
        match sidecar.objects.get(&slot.name) {
            Some(p) => {
                let values = [p.x, p.y, p.z, p.yaw_deg];
                if values.iter().any(|v| !v.is_finite()) {
                    let location = field_location(
                        &sidecar_path,
                        &sidecar_text,
                        &[Step::Key("objects")],
                        &slot.name,
                    );
                    return Err(Error::invalid(
                        location,
                        "finite numbers",
                        format!("{values:?}"),
                    ));
                }
                objects.push(ObjectPose {
                    position: [p.x, p.y, p.z],
                    yaw_rad: p.yaw_deg.to_radians(),
                });
            }
            None => {
                let location = Location::at(
                    &sidecar_path,
                    line_of(&sidecar_text, &[Step::Key("objects")]),
                    format!("objects.{}", slot.name),
                );
                return Err(Error::invalid(
                    location,
                    format!(
                        "the recorded pose of `{}` ({{x, y, z, yaw_deg}})",
                        slot.name
                    ),
                    "nothing",
                ));
            }
        }
    }
    if let Some(extra) = sidecar
        .objects
        .keys()
        .find(|k| !spec.objects.iter().any(|o| &o.name == *k))
    {
        let location = field_location(&sidecar_path, &sidecar_text, &[Step::Key("objects")], extra);
        return Err(Error::invalid(
            location,
            "an object the skill declares",
            format!("`{extra}`"),
        ));
    }
    let demo_ranges = resolve_ranges(
        &sidecar_path,
        &sidecar_text,
        &[Step::Key("ranges")],
        &sidecar.ranges,
        &spec.objects,
    )?;
    let mut ranges = Vec::with_capacity(spec.objects.len());
    for (slot, skill_range) in spec.objects.iter().zip(&spec.augmentation.ranges) {
        match demo_ranges.get(&slot.name).copied().or(*skill_range) {
            Some(range) => ranges.push(range),
            None => {
                return Err(Error::invalid(
                    Location::at(&sidecar_path, None, format!("ranges.{}", slot.name)),
                    format!(
                        "a pose range for `{}` here or in skill.yaml `augmentation.objects`",
                        slot.name
                    ),
                    "none",
                ));
            }
        }
    }

    let frame_pose = match spec.demo_frame {
        Frame::Base => Pose::identity(),
        Frame::Object(idx) => objects[idx].to_pose(),
    };
    let mut samples = read_demo_csv(csv_path)?;
    for sample in &mut samples {
        sample.pose = frame_pose.compose(&sample.pose);
    }
    let duration = samples
        .last()
        .map(|s| s.t_s - samples[0].t_s)
        .unwrap_or(0.0);
    for (idx, &via) in sidecar.via_s.iter().enumerate() {
        if !(via.is_finite() && via > 0.0 && via < duration) {
            let location = field_location(
                &sidecar_path,
                &sidecar_text,
                &[Step::Key("via_s")],
                &format!("[{idx}]"),
            )
            .clone();
            return Err(Error::invalid(
                Location {
                    line: line_of(&sidecar_text, &[Step::Key("via_s")]),
                    ..location
                },
                format!("a time inside the demo (0, {duration:.3}) s"),
                via.to_string(),
            ));
        }
    }
    Ok(Demo {
        name,
        path: csv_path.to_path_buf(),
        samples,
        objects,
        via_s: sidecar.via_s,
        ranges,
    })
}

/// Reads a demo CSV (`t,px,py,pz,qx,qy,qz,qw,g`). Quaternions are made sign-continuous
/// (`q` and `-q` are the same rotation; recorders flip freely) and time is shifted to start
/// at zero.
pub fn read_demo_csv(path: &Path) -> Result<Vec<DemoSample>, Error> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| csv_error(path, e))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(path, e))?
        .iter()
        .map(str::to_owned)
        .collect();
    if header != CSV_HEADER {
        return Err(Error::invalid(
            Location::at(path, Some(1), "header"),
            CSV_HEADER.join(","),
            header.join(","),
        ));
    }
    let mut samples: Vec<DemoSample> = Vec::new();
    let mut previous_q: Option<[f64; 4]> = None;
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(path, e))?;
        let line = record.position().map(|p| p.line() as usize);
        let mut values = [0.0f64; 9];
        for (idx, column) in CSV_HEADER.iter().enumerate() {
            let cell = record.get(idx).unwrap_or("");
            let value: f64 = cell.parse().map_err(|_| {
                Error::invalid(
                    Location::at(path, line, *column),
                    "a number",
                    format!("`{cell}`"),
                )
            })?;
            if !value.is_finite() {
                return Err(Error::invalid(
                    Location::at(path, line, *column),
                    "a finite number",
                    format!("`{cell}`"),
                ));
            }
            values[idx] = value;
        }
        let mut q = [values[4], values[5], values[6], values[7]];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > DEMO_UNIT_TOLERANCE {
            return Err(Error::invalid(
                Location::at(path, line, "qx,qy,qz,qw"),
                "a unit quaternion",
                format!("norm {norm:.6}"),
            ));
        }
        if let Some(p) = previous_q
            && p.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>() < 0.0
        {
            q = q.map(|v| -v);
        }
        previous_q = Some(q);
        let gripper = values[8];
        if !(-1.0..=1.0).contains(&gripper) {
            return Err(Error::invalid(
                Location::at(path, line, "g"),
                "a gripper command in [-1, 1]",
                gripper.to_string(),
            ));
        }
        if let Some(last) = samples.last()
            && values[0] <= last.t_s
        {
            return Err(Error::invalid(
                Location::at(path, line, "t"),
                format!("a time after {}", last.t_s),
                values[0].to_string(),
            ));
        }
        samples.push(DemoSample {
            t_s: values[0],
            pose: Pose::from_xyz_quat([values[1], values[2], values[3]], q),
            gripper,
        });
    }
    if samples.len() < MIN_DEMO_ROWS {
        return Err(Error::invalid(
            Location::file(path),
            format!("at least {MIN_DEMO_ROWS} rows"),
            format!("{} rows", samples.len()),
        ));
    }
    let t0 = samples[0].t_s;
    for sample in &mut samples {
        sample.t_s -= t0;
    }
    Ok(samples)
}

fn csv_error(path: &Path, error: csv::Error) -> Error {
    let line = error.position().map(|p| p.line() as usize);
    Error::Parse {
        location: Location {
            path: path.to_path_buf(),
            line,
            field: None,
        },
        message: error.to_string().to_lowercase(),
    }
}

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
            "at least one utterance",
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
