//! Finds the line of a key in block-style YAML, so that errors found after parsing (a
//! range with min > max, an unknown object name) can still name the line. serde_yaml
//! reports positions only for errors it finds itself.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::{Error, Location};

/// One step of a path into a YAML document.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// The 1-based line where `path` is written, or the line of its deepest prefix that is
/// found; `None` if not even the first step is found.
pub(crate) fn line_of(text: &str, path: &[Step<'_>]) -> Option<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let mut start = 0usize;
    let mut parent_indent: isize = -1;
    let mut found: Option<usize> = None;
    for step in path {
        let mut hit = None;
        let mut n_items = 0usize;
        let mut item_indent: Option<usize> = None;
        for (idx, raw) in lines.iter().enumerate().skip(start) {
            let content = raw.trim_start();
            if content.is_empty() || content.starts_with('#') {
                continue;
            }
            let indent = raw.len() - content.len();
            if idx > start && (indent as isize) <= parent_indent {
                break;
            }
            match step {
                Step::Key(key) => {
                    let body = content.strip_prefix("- ").unwrap_or(content);
                    let body_indent = indent + (content.len() - body.len());
                    if body
                        .strip_prefix(key)
                        .is_some_and(|rest| rest.starts_with(':'))
                        && (body_indent as isize) > parent_indent
                    {
                        hit = Some((idx, body_indent));
                        break;
                    }
                }
                Step::Index(wanted) => {
                    if content.starts_with("- ") || content == "-" {
                        let level = *item_indent.get_or_insert(indent);
                        if indent == level {
                            if n_items == *wanted {
                                hit = Some((idx, indent));
                                break;
                            }
                            n_items += 1;
                        }
                    }
                }
            }
        }
        match hit {
            Some((idx, indent)) => {
                found = Some(idx + 1);
                // A list item's keys sit two columns right of its dash.
                parent_indent = match step {
                    Step::Index(_) => indent as isize + 1,
                    Step::Key(_) => indent as isize,
                };
                start = idx;
            }
            None => break,
        }
    }
    found
}

/// The location of `field` under the key path `at`, with its line where found.
pub(crate) fn field_location(path: &Path, text: &str, at: &[Step<'_>], field: &str) -> Location {
    let mut steps = at.to_vec();
    steps.push(Step::Key(field));
    let dotted: Vec<String> = steps
        .iter()
        .map(|s| match s {
            Step::Key(k) => k.to_string(),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect();
    Location::at(
        path,
        line_of(text, &steps),
        dotted.join(".").replace(".[", "["),
    )
}

/// Checks a `[min, max]` range found at `at.name`.
pub(crate) fn check_range(
    path: &Path,
    text: &str,
    at: &[Step<'_>],
    name: &str,
    [lo, hi]: [f64; 2],
) -> Result<(), Error> {
    if !lo.is_finite() || !hi.is_finite() || lo > hi {
        return Err(Error::invalid(
            field_location(path, text, at, name),
            "[min, max] with min <= max",
            format!("[{lo}, {hi}]"),
        ));
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "id: a\naugmentation:\n  count: 3\n  objects:\n    cube:\n      x: [0, 1]\n      y: [1, 0]\nparameters:\n  - name: object\n    type: cube\n  - name: target\n    type: cube\n";

    #[test]
    fn finds_nested_keys_and_list_items() {
        assert_eq!(
            line_of(
                DOC,
                &[
                    Step::Key("augmentation"),
                    Step::Key("objects"),
                    Step::Key("cube"),
                    Step::Key("y")
                ]
            ),
            Some(7)
        );
        assert_eq!(
            line_of(
                DOC,
                &[Step::Key("parameters"), Step::Index(1), Step::Key("type")]
            ),
            Some(12)
        );
        assert_eq!(line_of(DOC, &[Step::Key("id")]), Some(1));
        assert_eq!(line_of(DOC, &[Step::Key("nothing")]), None);
    }
}
