//! Where a placing skill lets go: the first of its `placement` spots (`skill.yaml`) that
//! no other object takes. A second cube put in the drawer goes beside the first.
//!
//! The model knows one release spot per skill, the demos'. A call at another spot is
//! planned with the anchor object moved by the spot's offset from the demonstrated one:
//! trajectories move with their anchor, so the release moves by that offset. A spot is
//! used only where the moved anchor stays inside the anchor's augmentation range, where
//! the model was trained, or within 10% of its span past it, where it is evaluated.

use drom_core::skill::{Frame, PlacementSettings, Skill};
use drom_core::{ObjectPose, Scene, SceneObject};
use nalgebra::{Point3, Vector3};

/// Objects this close to the hand are what it holds (or is letting go of), not in the way.
const AT_THE_HAND_M: f64 = 0.08;
/// A moved anchor may lie this fraction of its range's span past either end: `drom eval
/// sim --expand 0.2` measures the model there (it widens each end by 10%), and a drawer
/// near the edge of its range otherwise had no spot left for a third cube.
const RANGE_MARGIN: f64 = 0.1;

/// The spot a call lets go at.
#[derive(Debug, Clone, PartialEq)]
pub struct Spot {
    /// 1-based among the skill's spots.
    pub number: usize,
    /// The anchor's pose to plan with: its real pose moved by the spot's offset.
    pub anchor: ObjectPose,
    /// For the call's detail, e.g. "spot 2 of 3 ((0.005, 0.000) in the drawer's frame)".
    pub note: String,
}

/// The first free spot of `skill`'s placement for an anchor object at `anchor`, with the
/// hand at `hand` (base frame). `None` for a skill without a placement or anchor; an error
/// that says why each spot was passed over when none is free.
pub fn choose_spot(
    skill: &Skill,
    anchor: &SceneObject,
    scene: &Scene,
    hand: [f64; 3],
) -> Option<Result<Spot, String>> {
    let placement: &PlacementSettings = skill.spec.placement.as_ref()?;
    let Frame::Object(slot) = skill.spec.anchor else {
        return None;
    };
    // Spots are in the anchor's frame as the demos saw it (a symmetric anchor's nearest
    // equivalent yaw).
    let (recorded_yaw, symmetry) = skill
        .demos
        .first()
        .map(|demo| {
            (
                demo.objects
                    .get(slot)
                    .map_or(anchor.pose.yaw_rad, |o| o.yaw_rad),
                demo.ranges.get(slot).and_then(|r| r.symmetry_rad),
            )
        })
        .unwrap_or((anchor.pose.yaw_rad, None));
    let frame = anchor.pose.anchor_frame(recorded_yaw, symmetry);
    let in_base = |[x, y]: [f64; 2]| frame.position + frame.orientation * Vector3::new(x, y, 0.0);
    let range = skill.spec.augmentation.ranges.get(slot).copied().flatten();
    let hand = Point3::from(hand);
    let others: Vec<&SceneObject> = scene
        .objects
        .iter()
        .filter(|o| o.id != anchor.id)
        .filter(|o| (Point3::from(o.pose.position) - hand).norm() > AT_THE_HAND_M)
        .collect();
    let first = placement.spots_m[0];
    let count = placement.spots_m.len();
    let mut passed_over = Vec::new();
    for (index, &spot) in placement.spots_m.iter().enumerate() {
        let label = format!("spot {} ({:.3}, {:.3})", index + 1, spot[0], spot[1]);
        let at = in_base(spot);
        let taken = others.iter().find(|o| {
            let d = Vector3::new(o.pose.position[0] - at.x, o.pose.position[1] - at.y, 0.0);
            d.norm() < placement.clearance_m
        });
        if let Some(object) = taken {
            passed_over.push(format!("{label}: `{}` is there", object.id.0));
            continue;
        }
        let shift = in_base(spot) - in_base(first);
        let moved = ObjectPose {
            position: [
                anchor.pose.position[0] + shift.x,
                anchor.pose.position[1] + shift.y,
                anchor.pose.position[2],
            ],
            yaw_rad: anchor.pose.yaw_rad,
        };
        if index > 0
            && let Some(range) = range
        {
            let inside = |value: f64, [low, high]: [f64; 2]| {
                let margin = RANGE_MARGIN * (high - low) + 1e-9;
                (low - margin..=high + margin).contains(&value)
            };
            if !inside(moved.position[0], range.x) || !inside(moved.position[1], range.y) {
                passed_over.push(format!(
                    "{label}: the `{}` would be planned at ({:.3}, {:.3}), outside its trained range and the model's evaluated margin",
                    anchor.id.0, moved.position[0], moved.position[1]
                ));
                continue;
            }
        }
        return Some(Ok(Spot {
            number: index + 1,
            anchor: moved,
            note: format!(
                "spot {} of {count} ({:.3}, {:.3}) in the `{}`'s frame",
                index + 1,
                spot[0],
                spot[1],
                anchor.id.0
            ),
        }));
    }
    Some(Err(format!(
        "no free spot to let go at: {}",
        passed_over.join("; ")
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use drom_core::ObjectId;
    use drom_core::skill::PoseRange;

    fn object(id: &str, kind: &str, position: [f64; 3], yaw_deg: f64) -> SceneObject {
        SceneObject {
            id: ObjectId(id.to_string()),
            kind: kind.to_string(),
            pose: ObjectPose {
                position,
                yaw_rad: yaw_deg.to_radians(),
            },
        }
    }

    fn placing_skill() -> Skill {
        let root = std::path::Path::new(
            &*std::env::var("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
        )
        .join("../..");
        let robots = drom_core::robot::load_robots(&root.join("robots"));
        let skills = drom_core::skill::load_skills(&root.join("skills"), &robots);
        let mut skill = skills
            .skills
            .into_iter()
            .find(|s| s.spec.id.0 == "place_in_drawer")
            .expect("the bundled place_in_drawer skill");
        skill.spec.placement = Some(PlacementSettings {
            spots_m: vec![[0.07, 0.0], [0.005, 0.0], [0.07, 0.09]],
            clearance_m: 0.06,
        });
        skill.spec.augmentation.ranges = vec![Some(PoseRange {
            x: [0.56, 0.68],
            y: [-0.12, 0.12],
            z: [0.08, 0.16],
            yaw_rad: [160f64.to_radians(), 200f64.to_radians()],
            symmetry_rad: None,
        })];
        skill
    }

    #[test]
    fn a_taken_spot_moves_the_anchor_to_the_next_free_one() {
        let skill = placing_skill();
        // Drawer facing the robot (yaw 180°): its x axis is base −x.
        let drawer = object("drawer", "drawer", [0.60, 0.0, 0.12], 180.0);
        let hand = [0.35, 0.0, 0.18];
        let held = object("red", "cube", [0.35, 0.0, 0.14], 0.0);
        let mut scene = Scene {
            objects: vec![drawer.clone(), held],
        };
        let spot = choose_spot(&skill, &drawer, &scene, hand).unwrap().unwrap();
        assert_eq!(
            (spot.number, spot.anchor),
            (1, drawer.pose),
            "the held cube is not in the way"
        );

        // A cube already where the demos let go (base x 0.60 − 0.07).
        scene
            .objects
            .push(object("blue", "cube", [0.53, 0.01, 0.06], 0.0));
        let spot = choose_spot(&skill, &drawer, &scene, hand).unwrap().unwrap();
        assert_eq!(spot.number, 2, "{}", spot.note);
        // Spot 2 is 6.5 cm deeper in the drawer: base +x.
        assert!(
            (spot.anchor.position[0] - 0.665).abs() < 1e-9,
            "{:?}",
            spot.anchor
        );
        assert!(spot.anchor.position[1].abs() < 1e-9);
        assert_eq!(spot.anchor.yaw_rad, drawer.pose.yaw_rad);
    }

    #[test]
    fn a_spot_whose_anchor_leaves_the_trained_range_is_passed_over() {
        let skill = placing_skill();
        // Deeper by 6.5 cm would put the drawer at x 0.725, past its range's 0.68.
        let drawer = object("drawer", "drawer", [0.66, 0.0, 0.12], 180.0);
        let scene = Scene {
            objects: vec![
                drawer.clone(),
                object("blue", "cube", [0.59, 0.0, 0.06], 0.0),
            ],
        };
        let spot = choose_spot(&skill, &drawer, &scene, [0.35, 0.0, 0.18])
            .unwrap()
            .unwrap();
        assert_eq!(spot.number, 3, "{}", spot.note);
        // 9 cm along the drawer's y, which is base −y.
        assert!(
            (spot.anchor.position[1] + 0.09).abs() < 1e-9,
            "{:?}",
            spot.anchor
        );

        let full = Scene {
            objects: vec![
                drawer.clone(),
                object("blue", "cube", [0.59, 0.0, 0.06], 0.0),
                object("green", "cube", [0.59, -0.09, 0.06], 0.0),
            ],
        };
        let why = choose_spot(&skill, &drawer, &full, [0.35, 0.0, 0.18])
            .unwrap()
            .unwrap_err();
        assert!(why.contains("`blue` is there"), "{why}");
        assert!(why.contains("outside its trained range"), "{why}");
        assert!(why.contains("`green` is there"), "{why}");
    }

    #[test]
    fn a_spot_just_past_the_trained_range_is_used() {
        let skill = placing_skill();
        // Deeper by 6.5 cm puts the drawer at x 0.69: 1 cm past 0.68, within 10% of the
        // range's 12 cm span.
        let drawer = object("drawer", "drawer", [0.625, 0.0, 0.12], 180.0);
        let scene = Scene {
            objects: vec![
                drawer.clone(),
                object("blue", "cube", [0.555, 0.0, 0.06], 0.0),
            ],
        };
        let spot = choose_spot(&skill, &drawer, &scene, [0.35, 0.0, 0.18])
            .unwrap()
            .unwrap();
        assert_eq!(spot.number, 2, "{}", spot.note);
        assert!(
            (spot.anchor.position[0] - 0.69).abs() < 1e-9,
            "{:?}",
            spot.anchor
        );
    }

    #[test]
    fn a_skill_without_placement_has_no_spot() {
        let mut skill = placing_skill();
        skill.spec.placement = None;
        let drawer = object("drawer", "drawer", [0.60, 0.0, 0.12], 180.0);
        let scene = Scene {
            objects: vec![drawer.clone()],
        };
        assert!(choose_spot(&skill, &drawer, &scene, [0.35, 0.0, 0.18]).is_none());
    }
}
