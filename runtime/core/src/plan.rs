//! Plans: what the planner produces and skills give as few-shot examples (the paper's
//! Appendix B JSON, plus a loop form for "every cube" requests:
//! `{"action": "for_each", "object": "cube", "do": [...]}`, written like a step so that
//! a small model reaches for it the way it reaches for any action).
//!
//! ```
//! use drom_core::plan::{PlanItem, PlanStep, expand};
//! use drom_core::{ObjectId, ObjectPose, Scene, SceneObject};
//!
//! let items: Vec<PlanItem> = serde_json::from_str(
//!     r#"[{"action": "grab_handle"},
//!         {"action": "for_each", "object": "cube",
//!          "do": [{"action": "pick_cube", "object": "each"}, {"action": "place_in_drawer"}]}]"#,
//! ).unwrap();
//! let cube = |id: &str| SceneObject {
//!     id: ObjectId(id.into()),
//!     kind: "cube".into(),
//!     pose: ObjectPose { position: [0.3, 0.0, 0.02], yaw_rad: 0.0 },
//! };
//! let scene = Scene { objects: vec![cube("red"), cube("blue")] };
//! let steps = expand(&items, &scene);
//! assert_eq!(steps.len(), 5);
//! assert_eq!(steps[3], PlanStep { action: "pick_cube".into(), object: Some("blue".into()) });
//! ```

use serde::{Deserialize, Serialize};

use crate::Scene;

/// The object placeholder inside a `for_each` body: the object of this iteration.
pub const EACH: &str = "each";

/// One skill call of a plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanStep {
    /// A skill id.
    pub action: String,
    /// The object argument, if the skill takes one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<String>,
}

/// The `action` of a loop entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LoopAction {
    /// `"for_each"`.
    #[serde(rename = "for_each")]
    ForEach,
}

/// A plan entry: one step, or steps repeated for every object of a type in the scene.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PlanItem {
    /// One skill call.
    Step(PlanStep),
    /// `{"action": "for_each", "object": "cube", "do": [...]}`; inside, `"object": "each"`
    /// names the current one.
    ForEach {
        /// Always `for_each`.
        #[serde(rename = "action")]
        marker: LoopAction,
        /// The object type iterated over, in scene order.
        #[serde(rename = "object")]
        for_each: String,
        /// The steps done for each.
        #[serde(rename = "do")]
        body: Vec<PlanStep>,
    },
}

/// The plan as the concrete skill calls it makes in `scene`.
pub fn expand(items: &[PlanItem], scene: &Scene) -> Vec<PlanStep> {
    let mut steps = Vec::new();
    for item in items {
        match item {
            PlanItem::Step(step) => steps.push(step.clone()),
            PlanItem::ForEach { for_each, body, .. } => {
                for object in scene.of_kind(for_each) {
                    for step in body {
                        let object_id = match step.object.as_deref() {
                            Some(EACH) => Some(object.id.0.clone()),
                            other => other.map(str::to_string),
                        };
                        steps.push(PlanStep {
                            action: step.action.clone(),
                            object: object_id,
                        });
                    }
                }
            }
        }
    }
    steps
}
