//! Task goals, judged on the world a run leaves: what a long-horizon request asked for,
//! as facts about the final state rather than about the calls that ran.
//!
//! A goal is a list of literals, written in the data file beside the request:
//!
//! | literal | holds when, in the final snapshot |
//! |---|---|
//! | `on(top, base)` | `top` rests on `base`: its bottom within 1 cm of `base`'s top, centres within 2.5 cm, tilted under 10° |
//! | `in_drawer(id)` | `id` is inside the drawer's interior volume |
//! | `drawer_closed` | the drawer is open by 5 mm or less (close_drawer's own bar) |
//! | `drawer_open` | the drawer is open by more than 5 mm |
//!
//! The snapshot is the simulator's `{"snapshot": true}` answer (objects by id with `x`,
//! `y`, `z` of their bottom, `centre_z`, `tilt_deg`; `drawer.opening_m` and
//! `drawer.inside`).

use std::fmt;

use serde::Serialize;
use serde_json::Value;

/// Centres of a stacked pair may be this far apart, horizontally (stack_cube's bar).
pub const ON_OFFSET_M: f64 = 0.025;
/// A stacked object's bottom may be this far from its base's top.
pub const ON_HEIGHT_TOLERANCE_M: f64 = 0.01;
/// A stacked object may be tilted this much.
pub const ON_TILT_DEG: f64 = 10.0;
/// A drawer open by this much or less is closed.
pub const DRAWER_CLOSED_M: f64 = 0.005;

/// One fact a task must leave true.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Goal {
    /// `top` rests on `base`.
    On {
        /// The object on top.
        top: String,
        /// The object under it.
        base: String,
    },
    /// The object is inside the drawer.
    InDrawer(String),
    /// The drawer is closed.
    DrawerClosed,
    /// The drawer is open.
    DrawerOpen,
}

/// A goal literal that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("goal `{text}`: {problem}")]
pub struct GoalError {
    /// The literal as written.
    pub text: String,
    /// What is wrong with it.
    pub problem: String,
}

impl Goal {
    /// Parses `on(a, b)`, `in_drawer(a)`, `drawer_closed` or `drawer_open`.
    pub fn parse(text: &str) -> Result<Goal, GoalError> {
        let error = |problem: &str| GoalError {
            text: text.to_string(),
            problem: problem.to_string(),
        };
        let trimmed = text.trim();
        let (name, args) = match trimmed.split_once('(') {
            Some((name, rest)) => {
                let inner = rest
                    .strip_suffix(')')
                    .ok_or_else(|| error("opens `(` without closing it"))?;
                let args: Vec<String> = inner.split(',').map(|a| a.trim().to_string()).collect();
                if args.iter().any(String::is_empty) {
                    return Err(error("an argument is empty"));
                }
                (name.trim(), args)
            }
            None => (trimmed, Vec::new()),
        };
        match (name, args.as_slice()) {
            ("on", [top, base]) => Ok(Goal::On {
                top: top.clone(),
                base: base.clone(),
            }),
            ("in_drawer", [id]) => Ok(Goal::InDrawer(id.clone())),
            ("drawer_closed", []) => Ok(Goal::DrawerClosed),
            ("drawer_open", []) => Ok(Goal::DrawerOpen),
            ("on" | "in_drawer" | "drawer_closed" | "drawer_open", _) => {
                Err(error("wrong number of arguments"))
            }
            _ => Err(error(
                "unknown; goals are on(top, base), in_drawer(id), drawer_closed and drawer_open",
            )),
        }
    }

    /// The objects the goal names.
    pub fn objects(&self) -> Vec<&str> {
        match self {
            Goal::On { top, base } => vec![top, base],
            Goal::InDrawer(id) => vec![id],
            Goal::DrawerClosed | Goal::DrawerOpen => Vec::new(),
        }
    }

    /// `Ok` when the goal holds in `snapshot`, else what the world shows instead.
    pub fn judge(&self, snapshot: &Value) -> Result<(), String> {
        let object = |id: &str| {
            let o = &snapshot["objects"][id];
            if o.is_object() {
                Ok(o)
            } else {
                Err(format!("the world has no object `{id}`"))
            }
        };
        let number = |o: &Value, key: &str| o[key].as_f64().unwrap_or(f64::NAN);
        let drawer = &snapshot["drawer"];
        let opening = || {
            drawer["opening_m"]
                .as_f64()
                .ok_or_else(|| "the world has no drawer".to_string())
        };
        match self {
            Goal::On { top, base } => {
                let (t, b) = (object(top)?, object(base)?);
                let base_height = 2.0 * (number(b, "centre_z") - number(b, "z"));
                let gap = number(t, "z") - (number(b, "z") + base_height);
                let offset =
                    (number(t, "x") - number(b, "x")).hypot(number(t, "y") - number(b, "y"));
                let tilt = number(t, "tilt_deg");
                if gap.abs() <= ON_HEIGHT_TOLERANCE_M
                    && offset <= ON_OFFSET_M
                    && tilt <= ON_TILT_DEG
                {
                    Ok(())
                } else {
                    Err(format!(
                        "{top} is not on {base}: {:.1} cm off its centre, {:.1} cm from its top, tilted {tilt:.0}°",
                        offset * 1e2,
                        gap * 1e2
                    ))
                }
            }
            Goal::InDrawer(id) => {
                object(id)?;
                let inside = drawer["inside"]
                    .as_array()
                    .ok_or_else(|| "the world has no drawer".to_string())?;
                if inside.iter().any(|v| v.as_str() == Some(id)) {
                    Ok(())
                } else {
                    let o = object(id)?;
                    Err(format!(
                        "{id} is not in the drawer (it is at {:.2}, {:.2}, {:.2})",
                        number(o, "x"),
                        number(o, "y"),
                        number(o, "z")
                    ))
                }
            }
            Goal::DrawerClosed => {
                let opening = opening()?;
                (opening <= DRAWER_CLOSED_M)
                    .then_some(())
                    .ok_or_else(|| format!("the drawer is open {:.1} cm", opening * 1e2))
            }
            Goal::DrawerOpen => {
                let opening = opening()?;
                (opening > DRAWER_CLOSED_M)
                    .then_some(())
                    .ok_or_else(|| "the drawer is closed".to_string())
            }
        }
    }
}

impl fmt::Display for Goal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Goal::On { top, base } => write!(f, "on({top}, {base})"),
            Goal::InDrawer(id) => write!(f, "in_drawer({id})"),
            Goal::DrawerClosed => write!(f, "drawer_closed"),
            Goal::DrawerOpen => write!(f, "drawer_open"),
        }
    }
}

/// Whether a task's goals hold in the final world.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalVerdict {
    /// Every goal holds.
    pub success: bool,
    /// What each goal that does not hold found instead, `goal: why`.
    pub unmet: Vec<String>,
}

/// Judges every goal of a task on `snapshot`.
pub fn judge(goals: &[Goal], snapshot: &Value) -> GoalVerdict {
    let unmet: Vec<String> = goals
        .iter()
        .filter_map(|goal| {
            goal.judge(snapshot)
                .err()
                .map(|why| format!("{goal}: {why}"))
        })
        .collect();
    GoalVerdict {
        success: unmet.is_empty() && !goals.is_empty(),
        unmet,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use serde_json::json;

    fn cube(x: f64, y: f64, z: f64) -> Value {
        json!({"x": x, "y": y, "z": z, "centre_z": z + 0.025, "tilt_deg": 0.0})
    }

    /// Red stacked on blue, green on the table, the drawer closed with nothing inside.
    fn stacked() -> Value {
        json!({
            "objects": {"red": cube(0.40, 0.01, 0.05), "blue": cube(0.40, 0.0, 0.0), "green": cube(0.3, -0.1, 0.0)},
            "drawer": {"opening_m": 0.001, "inside": []},
        })
    }

    #[test]
    fn goal_literals_parse_and_print_back() {
        for text in [
            "on(red, blue)",
            "in_drawer(green)",
            "drawer_closed",
            "drawer_open",
        ] {
            assert_eq!(Goal::parse(text).unwrap().to_string(), text);
        }
        assert_eq!(
            Goal::parse(" on( red ,blue ) ").unwrap(),
            Goal::On {
                top: "red".into(),
                base: "blue".into()
            }
        );
        for (bad, problem) in [
            ("on(red)", "wrong number"),
            ("in_drawer(red", "without closing"),
            ("under(red, blue)", "unknown"),
            ("on(red, )", "empty"),
        ] {
            let error = Goal::parse(bad).unwrap_err();
            assert!(error.to_string().contains(problem), "{bad}: {error}");
            assert!(error.to_string().contains(bad), "{error}");
        }
    }

    #[test]
    fn a_stack_on_the_wrong_cube_fails_its_goal() {
        let world = stacked();
        let on = |top: &str, base: &str| Goal::On {
            top: top.into(),
            base: base.into(),
        };
        assert!(judge(&[on("red", "blue")], &world).success);
        // Every call of "pick red, stack it on blue" can pass its own check while the
        // request asked for red on green: the world says no.
        let wrong = judge(&[on("red", "green")], &world);
        assert!(!wrong.success);
        assert!(wrong.unmet[0].contains("red is not on green"), "{wrong:?}");
        assert!(!judge(&[on("blue", "red")], &world).success);
        let mut tilted = world.clone();
        tilted["objects"]["red"]["tilt_deg"] = json!(30.0);
        assert!(!judge(&[on("red", "blue")], &tilted).success);
    }

    #[test]
    fn hiding_needs_the_cube_inside_and_the_drawer_closed() {
        let mut world = stacked();
        let hide = [Goal::InDrawer("green".into()), Goal::DrawerClosed];
        let not_yet = judge(&hide, &world);
        assert_eq!(not_yet.unmet.len(), 1, "{not_yet:?}");
        assert!(not_yet.unmet[0].contains("not in the drawer"));
        world["drawer"]["inside"] = json!(["green"]);
        assert!(judge(&hide, &world).success);
        world["drawer"]["opening_m"] = json!(0.2);
        let open = judge(&hide, &world);
        assert!(
            !open.success && open.unmet[0].contains("open 20.0 cm"),
            "{open:?}"
        );
        assert!(judge(&[Goal::DrawerOpen], &world).success);
    }

    #[test]
    fn a_goal_naming_what_the_world_lacks_fails_and_no_goal_is_no_success() {
        let world = stacked();
        let missing = judge(&[Goal::InDrawer("purple".into())], &world);
        assert!(!missing.success && missing.unmet[0].contains("no object `purple`"));
        let no_drawer = judge(&[Goal::DrawerClosed], &json!({"objects": {}}));
        assert!(!no_drawer.success && no_drawer.unmet[0].contains("no drawer"));
        assert!(!judge(&[], &world).success);
    }
}
