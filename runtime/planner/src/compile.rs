//! Plans compiled to rhai scripts, deterministically, and scripts read back as plans.

use std::path::{Path, PathBuf};

use drom_core::Scene;
use drom_core::plan::{EACH, PlanItem, PlanStep};
use drom_script::{CheckFailed, ScriptHost};

use crate::semantics::CheckedStep;

/// What the script header records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// The request, verbatim.
    pub request: String,
    /// Who planned it: `router (MiniLM + conformal)`, `embedded llama.cpp: SmolLM2 …`.
    pub planner: String,
    /// The model's reasoning, if any.
    pub thinking: Option<String>,
    /// When, as text (UTC).
    pub planned_at: String,
}

/// The body of a compiled plan: the model's items as given, or the completed steps when
/// the semantics inserted some (a loop cannot hold an inserted step).
#[derive(Debug, Clone, PartialEq)]
pub enum Body<'a> {
    /// The plan as the model wrote it.
    Items(&'a [PlanItem]),
    /// Expanded steps, some marked as added.
    Steps(&'a [CheckedStep]),
}

fn comment_line(text: &str) -> String {
    text.replace(['\n', '\r'], " ")
}

fn call(step: &PlanStep) -> String {
    match step.object.as_deref() {
        None => format!("{}();", step.action),
        Some(EACH) => format!("{}(object);", step.action),
        Some(id) => format!(
            "{}({});",
            step.action,
            serde_json::to_string(id).unwrap_or_default()
        ),
    }
}

/// The rhai script of a plan. Same inputs, same text.
pub fn to_script(header: &Header, body: &Body<'_>) -> String {
    let mut out = String::new();
    out.push_str(&format!("// Request: {}\n", comment_line(&header.request)));
    out.push_str(&format!("// Planner: {}\n", comment_line(&header.planner)));
    if let Some(thinking) = &header.thinking {
        out.push_str(&format!("// Thinking: {}\n", comment_line(thinking)));
    }
    out.push_str(&format!(
        "// Planned: {}\n",
        comment_line(&header.planned_at)
    ));
    let marks = matches!(body, Body::Steps(steps) if steps.iter().any(|s| s.added.is_some()));
    if marks {
        out.push_str(
            "// Steps marked `added` were inserted by the skills' requires/effects, not by the planner.\n",
        );
    }
    out.push_str("// Edit and rerun with `drom run` (no LLM needed).\n\n");
    match body {
        Body::Items(items) => {
            for item in items.iter() {
                match item {
                    PlanItem::Step(step) => out.push_str(&format!("{}\n", call(step))),
                    PlanItem::ForEach { for_each, body, .. } => {
                        out.push_str(&format!(
                            "for object in scene().objects({}) {{\n",
                            serde_json::to_string(for_each).unwrap_or_default()
                        ));
                        for step in body {
                            out.push_str(&format!("    {}\n", call(step)));
                        }
                        out.push_str("}\n");
                    }
                }
            }
        }
        Body::Steps(steps) => {
            for step in steps.iter() {
                match &step.added {
                    None => out.push_str(&format!("{}\n", call(&step.step))),
                    Some(reason) => out.push_str(&format!(
                        "{} // added: {}\n",
                        call(&step.step),
                        comment_line(reason)
                    )),
                }
            }
        }
    }
    out
}

/// The plan a script carries out in `scene`: its rehearsed skill calls.
pub fn plan_of_script(
    host: &ScriptHost,
    name: &str,
    source: &str,
    scene: &Scene,
) -> Result<Vec<PlanStep>, CheckFailed> {
    let script = host.check(name, source, scene)?;
    Ok(script
        .rehearsed
        .into_iter()
        .map(|call| PlanStep {
            action: call.skill,
            object: call.args.into_iter().next(),
        })
        .collect())
}

/// A file name for a request: lower case, words joined by `-`, at most 60 characters.
pub fn slug(request: &str) -> String {
    let mut slug = String::new();
    for word in request
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
    {
        if slug.len() + word.len() + 1 > 60 {
            break;
        }
        if !slug.is_empty() {
            slug.push('-');
        }
        slug.push_str(&word.to_ascii_lowercase());
    }
    if slug.is_empty() {
        slug.push_str("plan");
    }
    slug
}

/// Writes `scripts/plans/<slug>.rhai` atomically; returns the path.
pub fn save(scripts_dir: &Path, request: &str, script: &str) -> std::io::Result<PathBuf> {
    let dir = scripts_dir.join("plans");
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("{}.rhai", slug(request)));
    let temporary = dir.join(format!(".{}.rhai.part", slug(request)));
    std::fs::write(&temporary, script)?;
    std::fs::rename(&temporary, &path)?;
    Ok(path)
}
