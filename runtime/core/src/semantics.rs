//! Symbolic `requires` / `effects` of a skill, for checking and completing plans.
//!
//! A literal is `name`, `name(arg)` or either prefixed with `not `. In `skill.yaml` an
//! argument is the name of one of the skill's object slots (bound to the object the call
//! acts on), `_` (any object) or a literal id. Examples: `hand_empty`,
//! `holding(object)`, `not holding(_)`, `drawer_open`.

use std::fmt;

/// The argument of a literal, as written in `skill.yaml`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LiteralArg {
    /// One of the skill's object slots, by index into `SkillSpec::objects`.
    Slot(usize),
    /// `_`: any object.
    Any,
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
    /// Its argument, if any.
    pub arg: Option<LiteralArg>,
}

impl Literal {
    /// Parses `[not ]name[(arg)]`; `slots` are the skill's object slot names.
    pub fn parse(text: &str, slots: &[&str]) -> Result<Literal, String> {
        let trimmed = text.trim();
        let (negated, body) = match trimmed.strip_prefix("not ") {
            Some(rest) => (true, rest.trim()),
            None => (false, trimmed),
        };
        let (predicate, arg) = match body.split_once('(') {
            Some((name, rest)) => {
                let inner = rest
                    .strip_suffix(')')
                    .ok_or_else(|| format!("`{trimmed}` opens `(` without closing it"))?
                    .trim();
                let arg = if inner == "_" {
                    LiteralArg::Any
                } else if let Some(index) = slots.iter().position(|slot| *slot == inner) {
                    LiteralArg::Slot(index)
                } else if is_identifier(inner) {
                    LiteralArg::Id(inner.to_string())
                } else {
                    return Err(format!(
                        "`{inner}` in `{trimmed}` is not a slot name, `_` or an id"
                    ));
                };
                (name.trim(), Some(arg))
            }
            None => (body, None),
        };
        if !is_identifier(predicate) {
            return Err(format!(
                "`{trimmed}`: a predicate is a lower-case identifier such as `hand_empty` or `holding(object)`"
            ));
        }
        Ok(Literal {
            negated,
            predicate: predicate.to_string(),
            arg,
        })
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
        match &self.arg {
            None => Ok(()),
            Some(LiteralArg::Any) => f.write_str("(_)"),
            Some(LiteralArg::Id(id)) => write!(f, "({id})"),
            Some(LiteralArg::Slot(index)) => write!(f, "(#{index})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_parse_with_slots_wildcards_and_negation() {
        let slots = ["object"];
        let holding = Literal::parse("holding(object)", &slots).unwrap();
        assert_eq!(holding.arg, Some(LiteralArg::Slot(0)));
        let released = Literal::parse("not holding(_)", &slots).unwrap();
        assert!(released.negated);
        assert_eq!(released.arg, Some(LiteralArg::Any));
        assert_eq!(Literal::parse(" hand_empty ", &slots).unwrap().arg, None);
        assert!(Literal::parse("holding(object", &slots).is_err());
        assert!(Literal::parse("Holding", &slots).is_err());
        assert!(Literal::parse("on(a b)", &slots).is_err());
    }
}
