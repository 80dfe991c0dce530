//! The one reader of labelled JSONL files: every harness reads its lines here, with
//! errors that name the file, the line and the field.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use drom_core::plan::PlanStep;
use serde_json::Value;

use crate::goal::Goal;

/// A labelled file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum LabelledError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is wrong.
    #[error("{}:{line}: {problem}", .path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// Its 1-based line number.
        line: usize,
        /// What is wrong, naming the field.
        problem: String,
    },
}

/// What a line says the right answer is.
#[derive(Debug, Clone, PartialEq)]
pub enum Gold {
    /// One call of `skill` with these arguments (slot → object id).
    Skill {
        /// The skill.
        skill: String,
        /// Its arguments.
        args: BTreeMap<String, String>,
    },
    /// A multi-step task: any of `plans` is right.
    Plans {
        /// The valid plans.
        plans: Vec<Vec<PlanStep>>,
        /// The task kind the line declares (`stack`, `hide`, …), if any.
        task: Option<String>,
        /// What the final world must show (empty: the line has no final-state check).
        goal: Vec<Goal>,
    },
    /// Out of scope: the right answer is a refusal.
    Ood,
}

/// One labelled line.
#[derive(Debug, Clone)]
pub struct Labelled {
    /// Its 1-based line number.
    pub line: usize,
    /// The request.
    pub text: String,
    /// Its label.
    pub gold: Gold,
    /// The whole record, for fields only one harness reads (`scene`).
    pub record: Value,
}

impl Labelled {
    /// The valid plans: a single-skill line's one call, a task's plans, none for a refusal.
    pub fn gold_plans(&self) -> Option<Vec<Vec<PlanStep>>> {
        match &self.gold {
            Gold::Skill { skill, args } => Some(vec![vec![PlanStep {
                action: skill.clone(),
                object: args.values().next().cloned(),
            }]]),
            Gold::Plans { plans, .. } => Some(plans.clone()),
            Gold::Ood => None,
        }
    }
}

/// Reads every non-blank line of `path`: `{"text", "skill", "args"}`, `{"text", "plans",
/// "task"?, "goal"?}` or `{"text", "ood": true}`.
pub fn read(path: &Path) -> Result<Vec<Labelled>, LabelledError> {
    let text = std::fs::read_to_string(path).map_err(|source| LabelledError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        if raw.trim().is_empty() {
            continue;
        }
        let line = index + 1;
        let error = |problem: String| LabelledError::Line {
            path: path.to_path_buf(),
            line,
            problem,
        };
        let record: Value =
            serde_json::from_str(raw).map_err(|e| error(format!("not JSON: {e}")))?;
        let text = record["text"]
            .as_str()
            .ok_or_else(|| error("`text`: expected a string".to_string()))?
            .to_string();
        let gold = parse_gold(&record).map_err(error)?;
        lines.push(Labelled {
            line,
            text,
            gold,
            record,
        });
    }
    Ok(lines)
}

fn parse_gold(record: &Value) -> Result<Gold, String> {
    if let Some(skill) = record["skill"].as_str() {
        let args = record["args"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| v.as_str().map(|s| (k.clone(), s.to_string())))
                    .collect()
            })
            .unwrap_or_default();
        return Ok(Gold::Skill {
            skill: skill.to_string(),
            args,
        });
    }
    if record["ood"].as_bool() == Some(true) {
        return Ok(Gold::Ood);
    }
    if record.get("plans").is_none() {
        return Err("expected `skill`, `plans` or `\"ood\": true`".to_string());
    }
    let plans: Vec<Vec<PlanStep>> =
        serde_json::from_value(record["plans"].clone()).map_err(|e| format!("`plans`: {e}"))?;
    let task = match &record["task"] {
        Value::Null => None,
        Value::String(task) => Some(task.clone()),
        other => return Err(format!("`task`: expected a string, found {other}")),
    };
    let goal = match &record["goal"] {
        Value::Null => Vec::new(),
        Value::Array(literals) => literals
            .iter()
            .enumerate()
            .map(|(i, literal)| {
                let text = literal
                    .as_str()
                    .ok_or_else(|| format!("`goal[{i}]`: expected a string"))?;
                Goal::parse(text).map_err(|e| format!("`goal[{i}]`: {e}"))
            })
            .collect::<Result<_, _>>()?,
        other => {
            return Err(format!(
                "`goal`: expected a list of literals, found {other}"
            ));
        }
    };
    Ok(Gold::Plans { plans, task, goal })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn read_text(text: &str) -> Result<Vec<Labelled>, LabelledError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lines.jsonl");
        std::fs::write(&path, text).unwrap();
        read(&path)
    }

    #[test]
    fn every_kind_of_line_is_read_with_its_goal() {
        let lines = read_text(concat!(
            r#"{"text": "lift red", "skill": "pick_cube", "args": {"object": "red"}}"#,
            "\n\n",
            r#"{"text": "red on blue", "plans": [[{"action": "pick_cube", "object": "red"}, {"action": "stack_cube", "object": "blue"}]], "task": "stack", "goal": ["on(red, blue)"]}"#,
            "\n",
            r#"{"text": "bake", "ood": true}"#,
        ))
        .unwrap();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1].line, 3);
        let Gold::Plans { task, goal, .. } = &lines[1].gold else {
            panic!("{:?}", lines[1].gold)
        };
        assert_eq!(task.as_deref(), Some("stack"));
        assert_eq!(goal[0].to_string(), "on(red, blue)");
        assert_eq!(
            lines[0].gold_plans().unwrap()[0][0].object.as_deref(),
            Some("red")
        );
        assert_eq!(lines[2].gold, Gold::Ood);
    }

    #[test]
    fn a_bad_line_is_named_by_file_line_and_field() {
        for (text, field) in [
            (r#"{"skill": "pick_cube"}"#, "`text`"),
            (r#"{"text": "x"}"#, "expected `skill`"),
            (
                r#"{"text": "x", "plans": [], "goal": ["under(a, b)"]}"#,
                "`goal[0]`",
            ),
            (
                r#"{"text": "x", "plans": [], "goal": "on(a, b)"}"#,
                "`goal`",
            ),
            (r#"{"text": "x", "plans": [[{"verb": "pick"}]]}"#, "`plans`"),
            ("not json", "not JSON"),
        ] {
            let error = read_text(&format!("\n{text}\n")).unwrap_err().to_string();
            assert!(error.contains("lines.jsonl:2: "), "{error}");
            assert!(error.contains(field), "{text}: {error}");
        }
    }
}
