//! Symbolic `requires` / `effects` of a skill, for checking plans and searching for them.
//!
//! A literal is `name` or `name(arg, ...)`, either prefixed with `not `. In `skill.yaml`
//! an argument is the name of one of the skill's object slots (bound to the object the
//! call acts on), `_` (any object), `?name` (a variable, bound by the first positive
//! `requires` literal it appears in to the object that makes it hold) or a literal id.
//! Examples: `hand_empty`, `holding(object)`, `not holding(_)`, `on(?held, target)`.

use std::fmt;

/// An argument of a literal, as written in `skill.yaml`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LiteralArg {
    /// One of the skill's object slots, by index into `SkillSpec::objects`.
    Slot(usize),
    /// `_`: any object.
    Any,
    /// `?name`: whatever object a `requires` literal binds it to.
    Var(String),
    /// A fixed object id.
    Id(String),
}

/// One symbolic fact a skill needs or brings about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Literal {
    /// `not name(...)`: in `requires`, the fact must not hold; in `effects`, it is removed.
    pub negated: bool,
    /// The predicate (`holding`).
    pub predicate: String,
    /// Its arguments, none for a proposition such as `hand_empty`.
    pub args: Vec<LiteralArg>,
}

impl Literal {
    /// Parses `[not ]name[(arg, ...)]`; `slots` are the skill's object slot names.
    pub fn parse(text: &str, slots: &[&str]) -> Result<Literal, String> {
        let trimmed = text.trim();
        let (negated, body) = match trimmed.strip_prefix("not ") {
            Some(rest) => (true, rest.trim()),
            None => (false, trimmed),
        };
        let (predicate, args) = match body.split_once('(') {
            Some((name, rest)) => {
                let inner = rest
                    .strip_suffix(')')
                    .ok_or_else(|| {
                        format!(
                            "`{trimmed}` opens `(` without closing it (in a YAML `[...]` list, quote a literal with commas: \"on(?held, target)\")"
                        )
                    })?;
                let args = inner
                    .split(',')
                    .map(|arg| parse_arg(arg.trim(), slots, trimmed))
                    .collect::<Result<Vec<_>, _>>()?;
                (name.trim(), args)
            }
            None => (body, Vec::new()),
        };
        if !is_identifier(predicate) {
            return Err(format!(
                "`{trimmed}`: a predicate is a lower-case identifier such as `hand_empty` or `holding(object)`"
            ));
        }
        Ok(Literal {
            negated,
            predicate: predicate.to_string(),
            args,
        })
    }

    /// The variables (`?held`) among the arguments.
    pub fn variables(&self) -> impl Iterator<Item = &str> {
        self.args.iter().filter_map(|arg| match arg {
            LiteralArg::Var(name) => Some(name.as_str()),
            _ => None,
        })
    }
}

fn parse_arg(inner: &str, slots: &[&str], literal: &str) -> Result<LiteralArg, String> {
    if inner == "_" {
        Ok(LiteralArg::Any)
    } else if let Some(name) = inner.strip_prefix('?') {
        if is_identifier(name) {
            Ok(LiteralArg::Var(name.to_string()))
        } else {
            Err(format!(
                "`{inner}` in `{literal}`: a variable is `?` and a lower-case identifier"
            ))
        }
    } else if let Some(index) = slots.iter().position(|slot| *slot == inner) {
        Ok(LiteralArg::Slot(index))
    } else if is_identifier(inner) {
        Ok(LiteralArg::Id(inner.to_string()))
    } else {
        Err(format!(
            "`{inner}` in `{literal}` is not a slot name, `_`, a `?variable` or an id"
        ))
    }
}

fn is_identifier(text: &str) -> bool {
    let mut chars = text.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_lowercase() || c == '_')
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

/// Shows a literal in `skill.yaml` syntax, with slot indices as `#k`.
impl fmt::Display for Literal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.negated {
            f.write_str("not ")?;
        }
        f.write_str(&self.predicate)?;
        if self.args.is_empty() {
            return Ok(());
        }
        let args: Vec<String> = self
            .args
            .iter()
            .map(|arg| match arg {
                LiteralArg::Any => "_".to_string(),
                LiteralArg::Id(id) => id.clone(),
                LiteralArg::Var(name) => format!("?{name}"),
                LiteralArg::Slot(index) => format!("#{index}"),
            })
            .collect();
        write!(f, "({})", args.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_parse_with_slots_wildcards_variables_and_negation() {
        let slots = ["object", "target"];
        let holding = Literal::parse("holding(object)", &slots).unwrap();
        assert_eq!(holding.args, vec![LiteralArg::Slot(0)]);
        let released = Literal::parse("not holding(_)", &slots).unwrap();
        assert!(released.negated);
        assert_eq!(released.args, vec![LiteralArg::Any]);
        assert!(
            Literal::parse(" hand_empty ", &slots)
                .unwrap()
                .args
                .is_empty()
        );
        let on = Literal::parse("on(?held, target)", &slots).unwrap();
        assert_eq!(
            on.args,
            vec![LiteralArg::Var("held".to_string()), LiteralArg::Slot(1)]
        );
        assert_eq!(on.variables().collect::<Vec<_>>(), ["held"]);
        assert_eq!(on.to_string(), "on(?held, #1)");
        assert!(Literal::parse("holding(object", &slots).is_err());
        assert!(Literal::parse("Holding", &slots).is_err());
        assert!(Literal::parse("on(a b)", &slots).is_err());
        assert!(Literal::parse("on(?, b)", &slots).is_err());
    }
}
