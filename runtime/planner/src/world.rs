//! What the planner plans over: the live registry's skills and the current scene.

use drom_core::plan::{EACH, PlanItem, PlanStep, expand};
use drom_core::semantics::Literal;
use drom_core::skill::{PlannerExample, SkillSpec};
use drom_core::{Scene, SceneFile};
use drom_script::SkillSignature;

/// A skill as the planner sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillInfo {
    /// Name, description, parameters and fixtures.
    pub signature: SkillSignature,
    /// Names of all object slots, in the order `Literal::Slot` indexes them.
    pub slots: Vec<String>,
    /// Symbolic preconditions.
    pub requires: Vec<Literal>,
    /// Symbolic effects.
    pub effects: Vec<Literal>,
    /// Few-shot examples from `skill.yaml`.
    pub examples: Vec<PlannerExample>,
}

impl SkillInfo {
    /// From a loaded skill.
    pub fn of(spec: &SkillSpec) -> SkillInfo {
        SkillInfo {
            signature: SkillSignature::of(spec),
            slots: spec.objects.iter().map(|slot| slot.name.clone()).collect(),
            requires: spec.requires.clone(),
            effects: spec.effects.clone(),
            examples: spec.planner_examples.clone(),
        }
    }

    /// The id.
    pub fn id(&self) -> &str {
        &self.signature.id
    }
}

/// Skills plus the scene they would act in.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Every skill of the registry.
    pub skills: Vec<SkillInfo>,
    /// The perceived objects.
    pub scene: Scene,
    /// Symbolic facts true now (`hand_empty`).
    pub facts: Vec<String>,
}

/// Why a plan does not fit the world (an unknown action, a wrong object, an arity).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("step {step} ({action}): {reason}")]
pub struct InvalidStep {
    /// 1-based step of the expanded plan.
    pub step: usize,
    /// The action named.
    pub action: String,
    /// What is wrong.
    pub reason: String,
}

impl World {
    /// A world from loaded skills and a scene file.
    pub fn new(skills: &[SkillSpec], scene: &SceneFile) -> World {
        World {
            skills: skills.iter().map(SkillInfo::of).collect(),
            scene: scene.scene.clone(),
            facts: scene.facts.clone(),
        }
    }

    /// The skill with this id.
    pub fn skill(&self, id: &str) -> Option<&SkillInfo> {
        self.skills.iter().find(|s| s.id() == id)
    }

    /// Skills that can run in this scene: each fixture present once, each parameter with
    /// at least one candidate object. Only these reach the prompt and the grammar.
    pub fn available(&self) -> Vec<&SkillInfo> {
        self.skills
            .iter()
            .filter(|skill| {
                skill
                    .signature
                    .fixtures
                    .iter()
                    .all(|(_, kind)| self.scene.of_kind(kind).count() == 1)
                    && skill
                        .signature
                        .params
                        .iter()
                        .all(|(_, kind)| self.scene.of_kind(kind).next().is_some())
            })
            .collect()
    }

    /// Object types that some available skill takes as a parameter and the scene has.
    pub fn loopable_kinds(&self) -> Vec<String> {
        let mut kinds: Vec<String> = Vec::new();
        for skill in self.available() {
            for (_, kind) in &skill.signature.params {
                if !kinds.contains(kind) {
                    kinds.push(kind.clone());
                }
            }
        }
        kinds
    }

    /// The parameter objects a request names by id (`red` in "stack the red cube"), as
    /// whole words, underscores read as spaces, in the order named; `None` when it names none.
    pub fn mentioned_objects(&self, request: &str) -> Option<Vec<String>> {
        let words: Vec<String> = request
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_string)
            .collect();
        let text = format!(" {} ", words.join(" "));
        let kinds = self.loopable_kinds();
        let mut named: Vec<(usize, String)> = self
            .scene
            .objects
            .iter()
            .filter(|o| kinds.contains(&o.kind))
            .filter_map(|o| {
                let word = format!(" {} ", o.id.0.to_lowercase().replace('_', " "));
                text.find(&word).map(|at| (at, o.id.0.clone()))
            })
            .collect();
        // In the order the request names them: "red on blue" is not "blue on red".
        named.sort();
        let named: Vec<String> = named.into_iter().map(|(_, id)| id).collect();
        (!named.is_empty()).then_some(named)
    }

    /// Checks a plan's actions, objects and arities against the available skills.
    pub fn validate(&self, items: &[PlanItem]) -> Result<Vec<PlanStep>, InvalidStep> {
        for item in items {
            if let PlanItem::ForEach { for_each, body, .. } = item {
                if !self.loopable_kinds().contains(for_each) {
                    return Err(InvalidStep {
                        step: 0,
                        action: "for_each".to_string(),
                        reason: format!("no available skill takes a `{for_each}` from this scene"),
                    });
                }
                if body.is_empty() {
                    return Err(InvalidStep {
                        step: 0,
                        action: "for_each".to_string(),
                        reason: "an empty loop body".to_string(),
                    });
                }
            }
        }
        let steps = expand(items, &self.scene);
        let available = self.available();
        for (index, step) in steps.iter().enumerate() {
            let invalid = |reason: String| InvalidStep {
                step: index + 1,
                action: step.action.clone(),
                reason,
            };
            let Some(skill) = available.iter().find(|s| s.id() == step.action) else {
                let names: Vec<&str> = available.iter().map(|s| s.id()).collect();
                return Err(invalid(format!(
                    "not an available action; available: {}",
                    names.join(", ")
                )));
            };
            let args: Vec<String> = step.object.iter().cloned().collect();
            if step.object.as_deref() == Some(EACH) {
                return Err(invalid("`each` outside a for_each".to_string()));
            }
            skill
                .signature
                .check_call(&args, &self.scene)
                .map_err(invalid)?;
        }
        Ok(steps)
    }
}
