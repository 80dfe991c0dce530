use std::process::ExitCode;

use serde_json::json;

use crate::Cli;
use crate::load::{load, n_errors, print_errors};

pub fn run(cli: &Cli) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    if cli.json {
        let skills: Vec<_> = loaded
            .skills
            .skills
            .iter()
            .map(|s| {
                json!({
                    "id": s.spec.id.0, "robot": s.spec.robot, "description": s.spec.description,
                    "demos": s.demos.len(), "utterances": s.utterances.len(),
                    "objects": s.spec.objects.iter().map(|o| json!({"name": o.name, "type": o.kind, "parameter": o.role == drom_core::skill::SlotRole::Parameter})).collect::<Vec<_>>(),
                    "content_hash": s.content_hash,
                })
            })
            .collect();
        let errors: Vec<_> = loaded
            .robots
            .errors
            .iter()
            .chain(loaded.skills.errors.iter().map(|e| &e.error))
            .map(|e| json!({"location": e.location().to_string(), "error": e.to_string()}))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"skills": skills, "errors": errors}))?
        );
    } else {
        println!(
            "{:<16} {:<8} {:>5} {:>10}  objects",
            "skill", "robot", "demos", "utterances"
        );
        for s in &loaded.skills.skills {
            let objects: Vec<String> = s
                .spec
                .objects
                .iter()
                .map(|o| format!("{}: {}", o.name, o.kind))
                .collect();
            println!(
                "{:<16} {:<8} {:>5} {:>10}  {}",
                s.spec.id,
                s.spec.robot,
                s.demos.len(),
                s.utterances.len(),
                objects.join(", ")
            );
        }
        println!(
            "{} skills valid, {} invalid",
            loaded.skills.skills.len(),
            loaded.skills.errors.len()
        );
        print_errors(&loaded);
    }
    Ok(crate::load::exit_code(n_errors(&loaded) == 0))
}
