//! Finding a skill's object argument in a request ("pick up the **blue** cube").

use serde::Serialize;

/// What the request says about one parameter.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "status", content = "value", rename_all = "snake_case")]
pub enum Argument {
    /// Exactly one known object is named.
    Found(String),
    /// None of the known objects is named.
    Missing,
    /// Several are, and the wording does not tell which.
    Ambiguous(Vec<String>),
}

/// Words after which the object of a placement is named ("on the blue one").
const PLACEMENT_CUES: [&str; 5] = ["on", "onto", "atop", "over", "above"];

/// Finds which of `known` ids the request names, as whole words, case-insensitively.
/// `placement` says the parameter is where something goes (a stack target): then,
/// when several ids are named, the one after "on"/"onto"/"on top of" is taken.
pub fn extract_argument(request: &str, known: &[String], placement: bool) -> Argument {
    let words: Vec<String> = request
        .split(|c: char| !c.is_alphanumeric() && c != '_')
        .filter(|w| !w.is_empty())
        .map(|w| normalise(&w.to_lowercase()))
        .collect();
    let mut mentions: Vec<(usize, &String)> = Vec::new();
    for id in known {
        let wanted = normalise(&id.to_lowercase());
        if let Some(pos) = words.iter().rposition(|w| *w == wanted) {
            mentions.push((pos, id));
        }
    }
    mentions.sort();
    match mentions.as_slice() {
        [] => Argument::Missing,
        [(_, id)] => Argument::Found((*id).clone()),
        several => {
            if placement {
                let cued: Vec<&String> = several
                    .iter()
                    .filter(|(pos, _)| {
                        words[..*pos]
                            .iter()
                            .rev()
                            .take(3)
                            .any(|w| PLACEMENT_CUES.contains(&w.as_str()) || w == "top")
                    })
                    .map(|(_, id)| *id)
                    .collect();
                if let [one] = cued.as_slice() {
                    return Argument::Found((*one).clone());
                }
            }
            Argument::Ambiguous(several.iter().map(|(_, id)| (*id).clone()).collect())
        }
    }
}

/// British and American spellings of the same colour name.
fn normalise(word: &str) -> String {
    match word {
        "grey" => "gray".to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(request: &str, placement: bool, expected: Argument) {
        let known: Vec<String> = ["red", "blue", "green", "gray"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(
            extract_argument(request, &known, placement),
            expected,
            "{request}"
        );
    }

    #[test]
    fn arguments() {
        check(
            "pick up the Blue cube",
            false,
            Argument::Found("blue".into()),
        );
        check("grab the grey block", false, Argument::Found("gray".into()));
        check("pick up the cube", false, Argument::Missing);
        check("take the bluest thing", false, Argument::Missing);
        check(
            "pick the red or the blue one",
            false,
            Argument::Ambiguous(vec!["red".into(), "blue".into()]),
        );
        check(
            "put the red cube on top of the green one",
            true,
            Argument::Found("green".into()),
        );
        check("stack it onto blue", true, Argument::Found("blue".into()));
        check(
            "red and blue",
            true,
            Argument::Ambiguous(vec!["red".into(), "blue".into()]),
        );
    }
}
