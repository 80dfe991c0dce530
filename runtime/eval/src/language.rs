//! `drom eval language`: the router alone (with its deferral rules and argument
//! extraction) on labelled lines: per-skill precision, recall and F1, prediction-set
//! sizes, routing accuracy per kind of line, the confusion of gold against decision.

use std::collections::BTreeMap;
use std::path::Path;

use drom_core::SceneObject;
use drom_language::{Argument, Candidate, Decision, PlannerReason};
use drom_session::{Language, Registry};
use serde::Serialize;

use crate::EvalError;
use crate::labelled::{Gold, Labelled};

/// Candidates shown per record.
pub const NEAREST_IN_RECORD: usize = 3;

/// Where the router sent one line.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "route", rename_all = "snake_case")]
pub enum RecordDecision {
    /// One skill, with the arguments it found.
    Skill {
        /// The skill.
        skill: String,
        /// Its arguments by slot.
        args: BTreeMap<String, Argument>,
    },
    /// The planner, and why.
    Planner {
        /// The router's reason.
        reason: PlannerReason,
    },
}

/// One line.
#[derive(Debug, Clone, Serialize)]
pub struct LanguageRecord {
    /// The request.
    pub text: String,
    /// `skill`, `task` or `ood`.
    pub kind: &'static str,
    /// Where it went.
    pub decision: RecordDecision,
    /// The prediction set.
    pub set: Vec<String>,
    /// The set a relative score resolved, when one did.
    pub resolved_from: Option<Vec<String>>,
    /// The nearest skills, so a miss can be read without running `drom classify`.
    pub nearest: Vec<Candidate>,
    /// Right skill and argument (single-skill), or the planner (the others).
    pub right: bool,
}

/// One skill's precision, recall and F1 over the lines that name it.
#[derive(Debug, Clone, Serialize)]
pub struct SkillScores {
    /// The skill.
    pub skill: String,
    /// Routed to it and right, of all routed to it.
    pub precision: f64,
    /// Routed to it, of all lines labelled with it.
    pub recall: f64,
    /// Their harmonic mean.
    pub f1: f64,
    /// Lines labelled with it.
    pub support: f64,
}

/// Prediction-set sizes of one kind of line.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SetSizes {
    /// No skill in the set.
    pub empty: usize,
    /// One.
    pub singleton: usize,
    /// Several.
    pub several: usize,
}

/// Right answers of one kind of line.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct KindAccuracy {
    /// Lines right.
    pub right: usize,
    /// Lines.
    pub total: usize,
    /// `right / total`.
    pub accuracy: f64,
}

/// One cell of the confusion matrix.
#[derive(Debug, Clone, Serialize)]
pub struct ConfusionCell {
    /// The label: a skill, `task` or `ood`.
    pub gold: String,
    /// The decision: a skill or `planner`.
    pub decision: String,
    /// Lines.
    pub count: usize,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct LanguageReport {
    /// Per skill labelled in the file, in the registry's order.
    pub per_skill: Vec<SkillScores>,
    /// Per kind of line.
    pub set_sizes: BTreeMap<&'static str, SetSizes>,
    /// Per kind of line.
    pub routing: BTreeMap<&'static str, KindAccuracy>,
    /// Over every line.
    pub overall_accuracy: f64,
    /// Gold against decision, every non-empty cell.
    pub confusion: Vec<ConfusionCell>,
    /// Every line, in order.
    pub records: Vec<LanguageRecord>,
    /// The rows a confusion heat map shows: labelled skills in the registry's order, then
    /// `task` and `ood`.
    #[serde(skip)]
    pub rows: Vec<String>,
    /// Its columns: every skill, then `planner`.
    #[serde(skip)]
    pub cols: Vec<String>,
}

impl LanguageReport {
    /// Lines in a confusion cell.
    pub fn count(&self, gold: &str, decision: &str) -> usize {
        self.confusion
            .iter()
            .find(|c| c.gold == gold && c.decision == decision)
            .map_or(0, |c| c.count)
    }

    /// Right lines of every kind, and all lines.
    pub fn totals(&self) -> (usize, usize) {
        (
            self.routing.values().map(|k| k.right).sum(),
            self.routing.values().map(|k| k.total).sum(),
        )
    }
}

/// Checks that every single-skill line names a loaded skill, before any routing.
pub fn check_labels(path: &Path, lines: &[Labelled], registry: &Registry) -> Result<(), EvalError> {
    for line in lines {
        if let Gold::Skill { skill, .. } = &line.gold
            && registry.skills.get(skill).is_none()
        {
            return Err(EvalError::Line {
                path: path.to_path_buf(),
                line: line.line,
                problem: format!("`skill`: names skill `{skill}`, which is not loaded"),
            });
        }
    }
    Ok(())
}

/// Routes every line; a request may name any of `objects`.
pub fn language(
    registry: &Registry,
    language: &Language,
    objects: &[SceneObject],
    lines: &[Labelled],
) -> Result<LanguageReport, EvalError> {
    let skill_ids: Vec<String> = registry
        .skills
        .skills
        .iter()
        .map(|s| s.spec.id.0.clone())
        .collect();
    let mut records = Vec::with_capacity(lines.len());
    let mut set_sizes: BTreeMap<&'static str, SetSizes> = BTreeMap::new();
    let mut routing_right: BTreeMap<&'static str, [usize; 2]> = BTreeMap::new();
    let mut confusion: BTreeMap<(String, String), usize> = BTreeMap::new();
    let (mut tp, mut fp, mut fn_) = (
        BTreeMap::<String, usize>::new(),
        BTreeMap::<String, usize>::new(),
        BTreeMap::<String, usize>::new(),
    );
    for line in lines {
        let result = language.classify(&registry.skills, objects, &line.text)?;
        let kind = match line.gold {
            Gold::Skill { .. } => "skill",
            Gold::Plans { .. } => "task",
            Gold::Ood => "ood",
        };
        let sizes = set_sizes.entry(kind).or_default();
        match result.routing.set.len() {
            0 => sizes.empty += 1,
            1 => sizes.singleton += 1,
            _ => sizes.several += 1,
        }
        let predicted = match &result.routing.decision {
            Decision::Skill { skill } => skill.clone(),
            Decision::Planner { .. } => "planner".to_string(),
        };
        let gold_label = match &line.gold {
            Gold::Skill { skill, .. } => skill.clone(),
            Gold::Plans { .. } => "task".into(),
            Gold::Ood => "ood".into(),
        };
        *confusion
            .entry((gold_label.clone(), predicted.clone()))
            .or_default() += 1;
        let right = match &line.gold {
            Gold::Skill {
                skill,
                args: gold_args,
            } => predicted == *skill && args_match(&result.args, gold_args),
            Gold::Plans { .. } | Gold::Ood => predicted == "planner",
        };
        let tally = routing_right.entry(kind).or_default();
        tally[0] += usize::from(right);
        tally[1] += 1;
        if predicted != "planner" {
            if predicted == gold_label {
                *tp.entry(predicted.clone()).or_default() += 1;
            } else {
                *fp.entry(predicted.clone()).or_default() += 1;
            }
        }
        if matches!(line.gold, Gold::Skill { .. }) && predicted != gold_label {
            *fn_.entry(gold_label.clone()).or_default() += 1;
        }
        let decision = match &result.routing.decision {
            Decision::Skill { skill } => RecordDecision::Skill {
                skill: skill.clone(),
                args: result.args.clone(),
            },
            Decision::Planner { reason } => RecordDecision::Planner { reason: *reason },
        };
        records.push(LanguageRecord {
            text: line.text.clone(),
            kind,
            decision,
            set: result.routing.set.clone(),
            resolved_from: result.routing.resolved_from.clone(),
            nearest: result
                .routing
                .candidates
                .iter()
                .take(NEAREST_IN_RECORD)
                .cloned()
                .collect(),
            right,
        });
    }
    let per_skill = skill_ids
        .iter()
        .filter(|id| {
            lines
                .iter()
                .any(|l| matches!(&l.gold, Gold::Skill { skill, .. } if skill == *id))
        })
        .map(|id| {
            let count = |m: &BTreeMap<String, usize>| m.get(id).copied().unwrap_or(0) as f64;
            let (t, f, n) = (count(&tp), count(&fp), count(&fn_));
            let precision = if t + f > 0.0 { t / (t + f) } else { 0.0 };
            let recall = if t + n > 0.0 { t / (t + n) } else { 0.0 };
            let f1 = if precision + recall > 0.0 {
                2.0 * precision * recall / (precision + recall)
            } else {
                0.0
            };
            SkillScores {
                skill: id.clone(),
                precision,
                recall,
                f1,
                support: t + n,
            }
        })
        .collect();
    let (total_right, total) = routing_right
        .values()
        .fold((0, 0), |(r, t), v| (r + v[0], t + v[1]));
    let mut rows: Vec<String> = skill_ids
        .iter()
        .filter(|id| confusion.keys().any(|(g, _)| g == *id))
        .cloned()
        .collect();
    rows.extend(
        ["task", "ood"]
            .iter()
            .filter(|k| confusion.keys().any(|(g, _)| g == *k))
            .map(|k| k.to_string()),
    );
    let mut cols = skill_ids;
    cols.push("planner".into());
    Ok(LanguageReport {
        per_skill,
        set_sizes,
        routing: routing_right
            .into_iter()
            .map(|(kind, [right, total])| {
                let accuracy = right as f64 / total.max(1) as f64;
                (
                    kind,
                    KindAccuracy {
                        right,
                        total,
                        accuracy,
                    },
                )
            })
            .collect(),
        overall_accuracy: total_right as f64 / total.max(1) as f64,
        confusion: confusion
            .into_iter()
            .map(|((gold, decision), count)| ConfusionCell {
                gold,
                decision,
                count,
            })
            .collect(),
        records,
        rows,
        cols,
    })
}

/// A single-skill request is right only with the right argument. Gold files may name the
/// argument `object` whatever the parameter is called (the plan schema's name).
fn args_match(found: &BTreeMap<String, Argument>, gold: &BTreeMap<String, String>) -> bool {
    found.iter().all(|(name, argument)| {
        let wanted = gold.get(name).or_else(|| {
            if found.len() == 1 {
                gold.get("object")
            } else {
                None
            }
        });
        match (argument, wanted) {
            (Argument::Found(id), Some(w)) => id == w,
            (Argument::Found(_), None) => gold.is_empty(),
            // The request names no object and the label gives none: saying so is right.
            (Argument::Missing, None) => true,
            (_, _) => false,
        }
    })
}
