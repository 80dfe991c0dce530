//! Goals parsed against the bundled registry and scenes, and the search that plans them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use std::path::{Path, PathBuf};

use drom_core::SceneFile;
use drom_core::plan::PlanStep;
use drom_planner::World;
use drom_planner::search::{
    DEFAULT_NODE_LIMIT, GoalError, SearchFailure, goal_of_plan, parse_goal, plan_for,
    satisfiable_part, search, vocabulary,
};
use drom_planner::semantics::{check, state_after};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn world(scene: &str) -> World {
    let robots = drom_core::robot::load_robots(&root().join("robots"));
    let skills = drom_core::skill::load_skills(&root().join("skills"), &robots);
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    let specs: Vec<_> = skills.skills.into_iter().map(|s| s.spec).collect();
    World::new(
        &specs,
        &SceneFile::load(&root().join("scenes").join(scene)).unwrap(),
    )
}

fn goal(world: &World, texts: &[&str]) -> drom_planner::search::Goal {
    let texts: Vec<String> = texts.iter().map(|t| t.to_string()).collect();
    parse_goal(world, &texts).unwrap()
}

fn plan(world: &World, texts: &[&str]) -> Vec<String> {
    let found = search(world, &goal(world, texts), DEFAULT_NODE_LIMIT).unwrap();
    check(world, &found.steps).unwrap();
    found
        .steps
        .iter()
        .map(|s| match &s.object {
            Some(o) => format!("{}({o})", s.action),
            None => s.action.clone(),
        })
        .collect()
}

#[test]
fn the_vocabulary_comes_from_the_skills_effects_with_types_from_their_slots() {
    let world = world("lab.yaml");
    let signatures: Vec<String> = vocabulary(&world).iter().map(|p| p.signature()).collect();
    for wanted in [
        "on(cube, cube)",
        "in_drawer(cube)",
        "holding(cube)",
        "drawer_open",
        "battery_docked",
        "poured_into(container)",
    ] {
        assert!(
            signatures.contains(&wanted.to_string()),
            "{wanted} in {signatures:?}"
        );
    }
}

#[test]
fn stacking_hiding_and_towers_are_searched_to_their_shortest_plans() {
    let world = world("lab.yaml");
    assert_eq!(
        plan(&world, &["on(red, blue)"]),
        ["pick_cube(red)", "stack_cube(blue)"]
    );
    assert_eq!(
        plan(&world, &["in_drawer(yellow)", "not drawer_open"]),
        [
            "grab_handle",
            "open_drawer",
            "pick_cube(yellow)",
            "place_in_drawer",
            "close_drawer"
        ]
    );
    // "Leave it open" is a goal literal, not a step to omit.
    assert_eq!(
        plan(&world, &["in_drawer(yellow)", "drawer_open"]),
        [
            "grab_handle",
            "open_drawer",
            "pick_cube(yellow)",
            "place_in_drawer"
        ]
    );
    // A tower is built bottom up, whatever order the goal names it in.
    assert_eq!(
        plan(&world, &["on(red, blue)", "on(blue, green)"]),
        [
            "pick_cube(blue)",
            "stack_cube(green)",
            "pick_cube(red)",
            "stack_cube(blue)"
        ]
    );
    assert_eq!(
        plan(
            &world,
            &["on(purple, black)", "in_drawer(gray)", "not drawer_open"]
        )
        .len(),
        7
    );
    assert_eq!(
        plan(&world, &["drawer_open"]),
        ["grab_handle", "open_drawer"]
    );
    assert_eq!(
        plan(&world, &["poured_into(bowl)"]),
        ["pick_cup", "pour_liquid"]
    );
}

#[test]
fn every_cube_in_the_drawer_scales_with_the_scene() {
    let world = world("lab.yaml");
    let steps = plan(&world, &["in_drawer(all)", "not drawer_open"]);
    assert_eq!(steps.len(), 2 + 2 * 7 + 1, "{steps:?}");
    let steps = search(
        &world,
        &goal(&world, &["in_drawer(all)", "not drawer_open"]),
        DEFAULT_NODE_LIMIT,
    )
    .unwrap();
    // Guided: a few hundred states of the many thousands reachable.
    assert!(steps.expanded < 2_000, "{} states", steps.expanded);
    let steps = steps.steps;
    let end = state_after(&world, &steps).unwrap();
    assert!(!end.iter().any(|(p, _)| p == "drawer_open"));
}

#[test]
fn goals_that_do_not_fit_the_scene_are_refused_with_the_reason() {
    let world = world("lab.yaml");
    let parse = |texts: &[&str]| {
        let texts: Vec<String> = texts.iter().map(|t| t.to_string()).collect();
        parse_goal(&world, &texts)
    };
    assert!(matches!(
        parse(&["on(white, red)"]),
        Err(GoalError::NoSuchObject { .. })
    ));
    assert!(matches!(
        parse(&["on(drawer, red)"]),
        Err(GoalError::NoSuchObject { .. })
    ));
    assert!(matches!(
        parse(&["flying(red)"]),
        Err(GoalError::UnknownPredicate { .. })
    ));
    assert!(matches!(parse(&["on(red)"]), Err(GoalError::Arity { .. })));
    assert!(matches!(
        parse(&["drawer_open", "not drawer_open"]),
        Err(GoalError::Contradiction(_))
    ));
    // A cube on itself is unreachable even in the relaxation: refused without a search.
    let on_itself = goal(&world, &["on(red, red)"]);
    assert!(matches!(
        search(&world, &on_itself, DEFAULT_NODE_LIMIT),
        Err(SearchFailure::Unreachable(_))
    ));
    // Two cubes on one: the relaxation allows it, the search proves it impossible.
    let both = goal(&world, &["on(red, blue)", "on(green, blue)"]);
    assert!(search(&world, &both, 500).is_err());
}

#[test]
fn a_plan_yields_the_smallest_goal_that_reproduces_it() {
    let world = world("lab.yaml");
    let step = |action: &str, object: Option<&str>| PlanStep {
        action: action.to_string(),
        object: object.map(str::to_string),
    };
    let hide = [
        step("grab_handle", None),
        step("open_drawer", None),
        step("pick_cube", Some("red")),
        step("place_in_drawer", None),
        step("close_drawer", None),
    ];
    // Closing the drawer again is the tidy-up's; leaving it open must be said.
    assert_eq!(
        goal_of_plan(&world, &hide).unwrap().texts(),
        ["in_drawer(red)"]
    );
    assert_eq!(
        goal_of_plan(&world, &hide[..4]).unwrap().texts(),
        ["drawer_open", "in_drawer(red)"]
    );
    let stack = [
        step("pick_cube", Some("red")),
        step("stack_cube", Some("blue")),
    ];
    assert_eq!(
        goal_of_plan(&world, &stack).unwrap().texts(),
        ["on(red, blue)"]
    );
}

#[test]
fn the_goal_grammar_offers_only_literals_some_plan_can_reach() {
    let world = world("lab.yaml");
    let named = ["red".to_string(), "blue".to_string()];
    let gbnf = drom_planner::grammar::goal_constraint(&world, Some(&named)).gbnf;
    assert!(gbnf.contains("on(red, blue)"), "{gbnf}");
    assert!(!gbnf.contains("on(red, red)"));
    // Named cubes only, and no `all` when the request names its cubes.
    assert!(!gbnf.contains("green"));
    assert!(!gbnf.contains("in_drawer(all)"));
    let unnamed = drom_planner::grammar::goal_constraint(&world, Some(&[])).gbnf;
    assert!(unnamed.contains("in_drawer(all)"));
    assert!(unnamed.contains("not drawer_open"));
    assert!(!unnamed.contains("in_drawer(red)"));
}

#[test]
fn a_plan_sets_back_what_its_goal_does_not_name() {
    let world = world("lab.yaml");
    let names = |texts: &[&str]| -> Vec<String> {
        let found = plan_for(&world, &goal(&world, texts), DEFAULT_NODE_LIMIT).unwrap();
        check(&world, &found.steps).unwrap();
        found.steps.iter().map(|s| s.action.clone()).collect()
    };
    // The drawer was opened only to reach into it.
    assert_eq!(
        names(&["in_drawer(red)"]),
        [
            "grab_handle",
            "open_drawer",
            "pick_cube",
            "place_in_drawer",
            "close_drawer"
        ]
    );
    assert_eq!(
        names(&["in_drawer(red)", "drawer_open"]),
        ["grab_handle", "open_drawer", "pick_cube", "place_in_drawer"]
    );
    // A held cube cannot also leave the hand empty: the plan stays as found.
    assert_eq!(names(&["holding(red)"]), ["pick_cube"]);
    // Nothing to set back.
    assert_eq!(names(&["on(red, blue)"]), ["pick_cube", "stack_cube"]);
}

#[test]
fn a_goal_asking_two_places_at_once_keeps_the_part_that_covers_the_request() {
    let world = world("lab.yaml");
    let named = |ids: &[&str]| -> Vec<String> { ids.iter().map(|s| s.to_string()).collect() };
    let both = goal(&world, &["in_drawer(black)", "on(black, yellow)"]);
    assert!(search(&world, &both, 500).is_err());
    let (part, found) = satisfiable_part(&world, &both, &named(&["black", "yellow"])).unwrap();
    assert_eq!(part.texts(), ["on(black, yellow)"]);
    check(&world, &found.steps).unwrap();
    // No part without green's literal covers green: nothing is kept.
    let crowded = goal(&world, &["on(red, blue)", "on(green, blue)"]);
    assert!(satisfiable_part(&world, &crowded, &named(&["red", "green", "blue"])).is_none());
}
