//! What each bundled skill's demonstrator did: the objects and where they stood, where
//! the arm started, and the key poses it was guided through (in the anchor object's
//! frame). Ranges follow the paper (§4.2): Franka cube x ∈ [0.2, 0.5], y ∈ [−0.1, 0.1],
//! z ∈ [0, 0.05] m, yaw ∈ [0, 180]°; FANUC objects x ∈ [0.3, 0.7], y ∈ [0.3, 0.45],
//! z ∈ [0, 0.05] m, yaw ∈ [−30, 30]°. A multi-mode skill's demos each cover one mode
//! (the bottle's handle turned by 0, 90, 180, 270°), each with the paper's ±30°.

use std::f64::consts::PI;

use drom_core::{ObjectPose, Pose};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Helper for recipes: an object pose from degrees.
pub fn object(x: f64, y: f64, z: f64, yaw_deg: f64) -> ObjectPose {
    ObjectPose {
        position: [x, y, z],
        yaw_rad: yaw_deg.to_radians(),
    }
}

pub struct Range {
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub z: [f64; 2],
    pub yaw_deg: [f64; 2],
    pub symmetry_deg: Option<f64>,
}

pub struct Recipe {
    pub skill: &'static str,
    pub demos: Vec<DemoRecipe>,
}

pub enum Start {
    Base(Pose),
    /// In the anchor object's frame.
    Anchor(Pose),
}

pub struct DemoRecipe {
    pub note: &'static str,
    pub objects: Vec<(&'static str, ObjectPose)>,
    /// The object the key poses are written relative to (the first object).
    pub start: Start,
    pub initial_gripper: f64,
    pub keys: Vec<KeyFrame>,
    /// Per-demo ranges (multi-mode skills); the skill-wide ones live in skill.yaml.
    pub ranges: Vec<(&'static str, Range)>,
}

impl DemoRecipe {
    pub fn anchor_pose(&self) -> Pose {
        self.objects
            .first()
            .map(|(_, p)| p.to_pose())
            .unwrap_or_else(Pose::identity)
    }

    pub fn start_in_base(&self) -> Pose {
        match &self.start {
            Start::Base(pose) => *pose,
            Start::Anchor(pose) => self.anchor_pose().compose(pose),
        }
    }
}

pub struct KeyFrame {
    pub pose: Pose,
    pub move_s: f64,
    pub dwell_s: f64,
    pub gripper: Option<f64>,
    pub via: bool,
    pub arc: f64,
    /// Circle about this centre (anchor frame) this many turns, ending where it began.
    pub circle: Option<(Vector3<f64>, f64)>,
}

impl KeyFrame {
    pub fn target(&self, anchor: &Pose, current: &Pose) -> Pose {
        if self.circle.is_some() {
            *current
        } else {
            anchor.compose(&self.pose)
        }
    }

    fn via(mut self) -> Self {
        self.via = true;
        self
    }

    fn grip(mut self, command: f64) -> Self {
        self.gripper = Some(command);
        self
    }

    fn arc(mut self, arc: f64) -> Self {
        self.arc = arc;
        self
    }
}

fn key(
    position: [f64; 3],
    orientation: UnitQuaternion<f64>,
    move_s: f64,
    dwell_s: f64,
) -> KeyFrame {
    KeyFrame {
        pose: Pose {
            position: Vector3::from(position),
            orientation,
        },
        move_s,
        dwell_s,
        gripper: None,
        via: false,
        arc: 0.0,
        circle: None,
    }
}

fn circle(center: [f64; 3], turns: f64, duration_s: f64) -> KeyFrame {
    KeyFrame {
        pose: Pose::identity(),
        move_s: duration_s,
        dwell_s: 0.2,
        gripper: None,
        via: true,
        arc: 0.0,
        circle: Some((Vector3::from(center), turns)),
    }
}

fn from_axes(x: [f64; 3], y: [f64; 3], z: [f64; 3]) -> UnitQuaternion<f64> {
    let m = Matrix3::from_columns(&[Vector3::from(x), Vector3::from(y), Vector3::from(z)]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Tool pointing down, turned `yaw_deg` about the vertical.
fn down(yaw_deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians())
        * UnitQuaternion::from_euler_angles(PI, 0.0, 0.0)
}

/// Tool horizontal, pointing along −x of the object (into a handle or panel), fingers
/// closing vertically.
fn facing() -> UnitQuaternion<f64> {
    from_axes([0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0])
}

/// Pointing down into the object (−x) at `tilt_deg` below level, fingers side by side
/// along y: their fronts push a panel while the hand's body, which sits behind them at
/// this tilt, stays clear of the panel's top edge and the cabinet above it.
fn onto_panel(tilt_deg: f64) -> UnitQuaternion<f64> {
    let tilt = tilt_deg.to_radians();
    from_axes(
        [-tilt.sin(), 0.0, tilt.cos()],
        [0.0, 1.0, 0.0],
        [-tilt.cos(), 0.0, -tilt.sin()],
    )
}

/// The Panda's drawer grasp: pointing into the handle (−x of the object) but tilted
/// `tilt_deg` down, fingers closing across the bar. A Panda cannot hold its hand level at handle
/// height this close to its base (joint 6 runs out of range); tilted, the whole grab /
/// open / close path stays reachable from home.
fn into_handle(tilt_deg: f64) -> UnitQuaternion<f64> {
    let tilt = tilt_deg.to_radians();
    from_axes(
        [0.0, -1.0, 0.0],
        [-tilt.sin(), 0.0, tilt.cos()],
        [-tilt.cos(), 0.0, -tilt.sin()],
    )
}

/// Tool horizontal, pointing along +x of the object, fingers closing horizontally: a
/// side grasp of a cup.
fn side() -> UnitQuaternion<f64> {
    from_axes([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
}

/// Tool horizontal pointing along +y of the object (into a shelf).
fn into_shelf() -> UnitQuaternion<f64> {
    from_axes([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
}

/// `point` moved `distance_m` along the approach axis (tool z) of a hand turned `orientation`.
fn along_approach(point: [f64; 3], orientation: UnitQuaternion<f64>, distance_m: f64) -> [f64; 3] {
    (Vector3::from(point) + orientation * Vector3::z() * distance_m).into()
}

fn yawed(yaw_deg: f64, q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()) * q
}

fn pose(position: [f64; 3], orientation: UnitQuaternion<f64>) -> Pose {
    Pose {
        position: Vector3::from(position),
        orientation,
    }
}

fn fanuc_range(yaw_center_deg: f64, symmetry_deg: Option<f64>) -> Range {
    Range {
        x: [0.3, 0.7],
        y: [0.3, 0.45],
        z: [0.0, 0.05],
        yaw_deg: [yaw_center_deg - 30.0, yaw_center_deg + 30.0],
        symmetry_deg,
    }
}

const OPEN: f64 = -1.0;
const CLOSED: f64 = 1.0;
/// 5 cm between the fingers: enough round the 2 cm handle bar, and the finger on the
/// panel's side stays clear of it with the hand tilted.
const AROUND_HANDLE: f64 = -0.25;
const PANDA_HOME: [f64; 3] = [0.30, 0.0, 0.45];
const FANUC_HOME: [f64; 3] = [0.45, 0.10, 0.65];
/// How far the hand tilts down from level to grasp the handle and to push the drawer
/// shut. Less tilt runs joint 6 onto its stop as the drawer comes out; 60° puts the finger
/// on the panel's side onto the panel (robots/panda/README.md).
const GRASP_TILT_DEG: f64 = 55.0;
/// Where the TCP closes on the handle, in the drawer's frame.
const HANDLE_GRASP: [f64; 3] = [0.005, 0.0, 0.0];
/// grab_handle's last stretch runs along the tilted hand's own axis, so the bar enters
/// the fingers head-on with 1.5 cm to spare on both sides. Coming in level swept it
/// diagonally past the far fingertip, within 6 mm of it at the demonstrated grasp.
const HANDLE_APPROACH_M: f64 = 0.10;
const PUSH_TILT_DEG: f64 = 70.0;
/// Where close_drawer's fingertips come down in front of the open drawer's panel.
const PANEL_PUSH_START_M: f64 = 0.235;
/// How far open_drawer's demo pulls; the drawer's slide stops at 0.25 m.
const OPEN_DRAWER_PULL_M: f64 = 0.22;
/// The drawer as the Franka scenes have it: facing the robot, 0.70 m in front (at 0.62 the
/// open handle was too near the base for most of the augmented grasps).
const DRAWER_FRONT: (f64, f64, f64, f64) = (0.70, 0.0, 0.12, 180.0);
/// The four handle orientations of the multi-mode FANUC skills.
const MODES: [f64; 4] = [0.0, 90.0, 180.0, 270.0];

pub fn all() -> Vec<Recipe> {
    let (dx, dy, dz, dyaw) = DRAWER_FRONT;
    vec![
        Recipe {
            skill: "pick_cube",
            demos: vec![DemoRecipe {
                note: "cube on the table, approached from above, grasped across two faces, lifted 16 cm",
                objects: vec![("object", object(0.36, 0.02, 0.0, 20.0))],
                start: Start::Base(pose([0.30, -0.02, 0.42], down(0.0))),
                initial_gripper: OPEN,
                keys: vec![
                    key([0.0, 0.0, 0.13], down(0.0), 1.8, 0.2).via().arc(0.08),
                    key([0.0, 0.0, 0.025], down(0.0), 1.0, 0.6).grip(CLOSED),
                    key([0.0, 0.0, 0.16], down(0.0), 1.2, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "stack_cube",
            demos: vec![DemoRecipe {
                note: "holding a cube; brought over the target cube, aligned, lowered and released",
                objects: vec![("target", object(0.42, -0.04, 0.0, 60.0))],
                start: Start::Base(pose([0.30, 0.05, 0.19], down(10.0))),
                initial_gripper: CLOSED,
                keys: vec![
                    key([0.0, 0.0, 0.15], down(0.0), 1.8, 0.2).via().arc(0.1),
                    key([0.0, 0.0, 0.078], down(0.0), 1.0, 0.6).grip(OPEN),
                    key([0.0, 0.0, 0.17], down(0.0), 1.0, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "grab_handle",
            demos: [(object(dx, dy, dz, dyaw), "drawer in front of the robot", [0.64, 0.76], [-0.12, 0.12], [160.0, 200.0]), (object(0.38, 0.46, 0.12, -90.0), "drawer to the robot's left, turned 90°", [0.30, 0.46], [0.40, 0.52], [-110.0, -70.0])]
                .into_iter()
                .map(|(drawer, note, x, y, yaw)| DemoRecipe {
                    note,
                    objects: vec![("drawer", drawer)],
                    start: Start::Base(pose(PANDA_HOME, down(0.0))),
                    initial_gripper: AROUND_HANDLE,
                    keys: vec![
                        key(along_approach(HANDLE_GRASP, into_handle(GRASP_TILT_DEG), -HANDLE_APPROACH_M), into_handle(GRASP_TILT_DEG), 2.2, 0.1).arc(0.1),
                        key(HANDLE_GRASP, into_handle(GRASP_TILT_DEG), 1.0, 0.6).grip(CLOSED),
                    ],
                    ranges: vec![("drawer", Range { x, y, z: [0.08, 0.16], yaw_deg: yaw, symmetry_deg: None })],
                })
                .collect(),
        },
        Recipe {
            skill: "open_drawer",
            demos: vec![DemoRecipe {
                note: "handle held; drawer pulled straight out 22 cm, handle released, hand withdrawn",
                objects: vec![("drawer", object(dx, dy, dz, dyaw))],
                start: Start::Anchor(pose(HANDLE_GRASP, into_handle(GRASP_TILT_DEG))),
                initial_gripper: CLOSED,
                // The hand lags the pull by 1-2 cm against the drawer's damping, so the demo
                // overshoots the 20 cm the later skills need.
                keys: vec![key([OPEN_DRAWER_PULL_M, 0.0, 0.0], into_handle(GRASP_TILT_DEG), 2.6, 0.6).grip(AROUND_HANDLE), key([OPEN_DRAWER_PULL_M + 0.035, 0.0, 0.05], into_handle(GRASP_TILT_DEG), 1.2, 0.2)],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "place_in_drawer",
            demos: vec![DemoRecipe {
                note: "holding a cube; raised in front of the open drawer, carried over its front panel, lowered inside and released",
                objects: vec![("drawer", object(dx, dy, dz, dyaw))],
                start: Start::Base(pose([0.32, 0.0, 0.18], down(0.0))),
                initial_gripper: CLOSED,
                keys: vec![
                    // The open drawer's front panel stands 9 cm above its handle: the cube
                    // rises in front of it before crossing, so a low start cannot cut through.
                    key([0.24, 0.0, 0.16], down(180.0), 1.4, 0.1).via(),
                    key([0.07, 0.0, 0.15], down(180.0), 1.4, 0.2).via(),
                    key([0.07, 0.0, -0.04], down(180.0), 1.2, 0.6).grip(OPEN),
                    key([0.07, 0.0, 0.15], down(180.0), 1.0, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "close_drawer",
            demos: vec![DemoRecipe {
                note: "from above the open drawer; hand brought over the front panel, lowered in front of it and pushed it shut",
                objects: vec![("drawer", object(dx, dy, dz, dyaw))],
                start: Start::Anchor(pose([0.07, 0.0, 0.15], down(180.0))),
                initial_gripper: OPEN,
                keys: vec![
                    // Over the panel's top edge (9 cm above the handle) and 2 cm in front of
                    // a 23 cm open panel, so any opening open_drawer leaves works.
                    key([PANEL_PUSH_START_M, 0.0, 0.17], onto_panel(PUSH_TILT_DEG), 1.8, 0.1).via(),
                    // The fingertips meet the panel 4-5 cm above the bar, well clear of it.
                    key([PANEL_PUSH_START_M, 0.0, 0.025], onto_panel(PUSH_TILT_DEG), 1.0, 0.15).via(),
                    // Until the panel is flush with the cabinet; the drawer's stop takes the
                    // last few millimetres.
                    key([-0.05, 0.0, 0.025], onto_panel(PUSH_TILT_DEG), 2.4, 0.2).via(),
                    key([0.06, 0.0, 0.16], onto_panel(PUSH_TILT_DEG), 1.0, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "pick_battery",
            demos: [(0.0, object(0.50, 0.38, 0.0, 10.0), "battery lengthwise; grasped by its top handle"), (90.0, object(0.45, 0.36, 0.0, 95.0), "battery crosswise; grasped by its top handle, wrist turned 90°")]
                .into_iter()
                .map(|(mode, battery, note)| DemoRecipe {
                    note,
                    objects: vec![("battery", battery)],
                    start: Start::Base(pose(FANUC_HOME, down(0.0))),
                    initial_gripper: OPEN,
                    keys: vec![
                        key([0.0, 0.0, 0.28], down(0.0), 2.2, 0.25).via().arc(0.08),
                        key([0.0, 0.0, 0.115], down(0.0), 1.2, 0.7).grip(CLOSED),
                        key([0.0, 0.0, 0.32], down(0.0), 1.5, 0.2),
                    ],
                    ranges: vec![("battery", fanuc_range(mode, Some(180.0)))],
                })
                .collect(),
        },
        Recipe {
            skill: "place_battery",
            demos: [(0.0, object(0.55, 0.40, 0.0, 0.0), "dock lengthwise"), (90.0, object(0.40, 0.35, 0.0, 90.0), "dock crosswise")]
                .into_iter()
                .map(|(mode, dock, note)| DemoRecipe {
                    note,
                    objects: vec![("dock", dock)],
                    start: Start::Base(pose([0.50, 0.36, 0.33], down(mode + 5.0))),
                    initial_gripper: CLOSED,
                    keys: vec![
                        key([0.0, 0.0, 0.30], down(0.0), 2.0, 0.25).via().arc(0.08),
                        key([0.0, 0.0, 0.118], down(0.0), 1.4, 0.7).grip(OPEN),
                        key([0.0, 0.0, 0.30], down(0.0), 1.2, 0.2),
                    ],
                    ranges: vec![("dock", fanuc_range(mode, Some(180.0)))],
                })
                .collect(),
        },
        Recipe {
            skill: "pick_bottle",
            demos: MODES
                .iter()
                .map(|&mode| DemoRecipe {
                    note: "bottle with a side handle; one finger hooked through the handle from outside, then lifted",
                    objects: vec![("bottle", object(0.50, 0.38, 0.0, mode + 8.0))],
                    start: Start::Base(pose(FANUC_HOME, down(0.0))),
                    initial_gripper: OPEN,
                    keys: vec![
                        key([0.24, 0.0, 0.16], facing(), 2.4, 0.25).via().arc(0.1),
                        key([0.085, 0.0, 0.16], facing(), 1.2, 0.7).grip(CLOSED),
                        key([0.085, 0.0, 0.30], facing(), 1.4, 0.2),
                    ],
                    ranges: vec![("bottle", fanuc_range(mode, None))],
                })
                .collect(),
        },
        Recipe {
            skill: "place_bottle",
            demos: MODES
                .iter()
                .map(|&mode| DemoRecipe {
                    note: "bottle held by its handle; set down upright on the target and the finger drawn out",
                    objects: vec![("target", object(0.52, 0.40, 0.0, mode - 6.0))],
                    start: Start::Base(pose([0.45, 0.33, 0.30], yawed(mode, facing()))),
                    initial_gripper: CLOSED,
                    keys: vec![
                        key([0.085, 0.0, 0.32], facing(), 2.2, 0.25).via().arc(0.08),
                        key([0.085, 0.0, 0.165], facing(), 1.3, 0.7).grip(OPEN),
                        key([0.24, 0.0, 0.165], facing(), 1.2, 0.2).via(),
                        key([0.24, 0.0, 0.32], facing(), 1.0, 0.2),
                    ],
                    ranges: vec![("target", fanuc_range(mode, None))],
                })
                .collect(),
        },
        Recipe {
            skill: "pick_cup",
            demos: MODES
                .iter()
                .map(|&mode| DemoRecipe {
                    note: "full cup; approached from the side away from its handle, grasped level, lifted slowly",
                    objects: vec![("cup", object(0.48, 0.37, 0.0, mode + 5.0))],
                    start: Start::Base(pose(FANUC_HOME, down(0.0))),
                    initial_gripper: OPEN,
                    keys: vec![
                        key([-0.16, 0.0, 0.07], side(), 2.3, 0.25).via().arc(0.1),
                        key([0.0, 0.0, 0.07], side(), 1.3, 0.7).grip(CLOSED),
                        key([0.0, 0.0, 0.22], side(), 2.0, 0.3),
                    ],
                    ranges: vec![("cup", fanuc_range(mode, None))],
                })
                .collect(),
        },
        Recipe {
            skill: "pour_liquid",
            demos: MODES
                .iter()
                .map(|&mode| DemoRecipe {
                    note: "cup held level; brought beside the container, tilted 100° to pour, held, set upright",
                    objects: vec![("container", object(0.55, 0.40, 0.0, mode - 4.0))],
                    start: Start::Base(pose([0.45, 0.32, 0.24], yawed(mode, side()))),
                    initial_gripper: CLOSED,
                    keys: vec![
                        key([-0.09, 0.0, 0.22], side(), 2.2, 0.3).via().arc(0.06),
                        key([-0.07, 0.0, 0.20], side() * UnitQuaternion::from_euler_angles(0.0, 100f64.to_radians(), 0.0), 1.8, 1.0).via(),
                        key([-0.09, 0.0, 0.22], side(), 1.5, 0.3).via(),
                        key([-0.20, 0.0, 0.26], side(), 1.2, 0.2),
                    ],
                    ranges: vec![("container", fanuc_range(mode, None))],
                })
                .collect(),
        },
        Recipe {
            skill: "co_transport",
            demos: vec![DemoRecipe {
                note: "heavy box held together with a person; lifted, carried 45 cm level, set down",
                objects: vec![("load", object(0.50, 0.40, 0.0, 5.0))],
                start: Start::Anchor(pose([0.0, 0.0, 0.12], down(0.0))),
                initial_gripper: CLOSED,
                keys: vec![
                    key([0.0, 0.0, 0.30], down(0.0), 1.5, 0.3).via(),
                    key([0.0, -0.45, 0.32], down(0.0), 4.0, 0.3).via().arc(0.03),
                    key([0.0, -0.45, 0.14], down(0.0), 1.5, 0.3),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "shelf",
            demos: vec![DemoRecipe {
                note: "tool threaded into the shelf's top bay, down the inner channel to the bottom bay, back up and out",
                objects: vec![("shelf", object(0.50, 0.42, 0.0, -5.0))],
                start: Start::Base(pose(FANUC_HOME, down(0.0))),
                initial_gripper: OPEN,
                keys: vec![
                    key([0.0, -0.15, 0.45], into_shelf(), 2.2, 0.2).via().arc(0.1),
                    key([0.0, 0.05, 0.45], into_shelf(), 1.2, 0.2).via(),
                    key([0.0, 0.05, 0.12], into_shelf(), 2.5, 0.2).via(),
                    key([0.0, 0.05, 0.45], into_shelf(), 2.5, 0.2).via(),
                    key([0.0, -0.15, 0.45], into_shelf(), 1.2, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "button",
            demos: MODES
                .iter()
                .map(|&mode| DemoRecipe {
                    note: "push button on a small panel; approached along its axis, pressed 6 mm, released",
                    objects: vec![("button", object(0.52, 0.38, 0.02, mode + 6.0))],
                    start: Start::Base(pose(FANUC_HOME, down(0.0))),
                    initial_gripper: CLOSED,
                    keys: vec![
                        key([0.14, 0.0, 0.10], facing(), 2.2, 0.25).via().arc(0.1),
                        key([0.012, 0.0, 0.10], facing(), 1.0, 0.15).via(),
                        key([-0.006, 0.0, 0.10], facing(), 0.5, 0.3).via(),
                        key([0.05, 0.0, 0.10], facing(), 0.6, 0.15).via(),
                        key([0.16, 0.0, 0.16], facing(), 1.0, 0.2),
                    ],
                    ranges: vec![("button", fanuc_range(mode, None))],
                })
                .collect(),
        },
        Recipe {
            skill: "slide",
            demos: vec![DemoRecipe {
                note: "nut gripped at one end of a 20 cm slot, slid along it at constant height, released",
                objects: vec![("slot", object(0.50, 0.38, 0.0, 0.0))],
                start: Start::Base(pose(FANUC_HOME, down(0.0))),
                initial_gripper: OPEN,
                keys: vec![
                    key([0.0, -0.10, 0.12], down(0.0), 2.0, 0.2).via().arc(0.08),
                    key([0.0, -0.10, 0.02], down(0.0), 1.0, 0.6).grip(CLOSED),
                    key([0.0, 0.10, 0.02], down(0.0), 3.0, 0.6).grip(OPEN),
                    key([0.0, 0.10, 0.12], down(0.0), 1.0, 0.2),
                ],
                ranges: vec![],
            }],
        },
        Recipe {
            skill: "stir",
            demos: vec![DemoRecipe {
                note: "spoon held upright; lowered into the pot, five turns of 3 cm radius, lifted out",
                objects: vec![("container", object(0.50, 0.38, 0.0, 0.0))],
                start: Start::Base(pose(FANUC_HOME, down(0.0))),
                initial_gripper: CLOSED,
                keys: vec![
                    key([0.03, 0.0, 0.30], down(0.0), 2.0, 0.2).via().arc(0.08),
                    key([0.03, 0.0, 0.10], down(0.0), 1.5, 0.2).via(),
                    circle([0.0, 0.0, 0.10], 5.0, 6.0),
                    key([0.03, 0.0, 0.30], down(0.0), 1.5, 0.2),
                ],
                ranges: vec![],
            }],
        },
    ]
}
