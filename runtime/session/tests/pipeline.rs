//! The request pipeline in-process, on the bundled skills and the real MiniLM (which the
//! README's set-up installs): where requests go in the lab scene, and why.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drom_core::SceneFile;
use drom_language::{ConformalOptions, Encoder};
use drom_session::{
    Deferral, Home, Language, LazyPlanner, Pipeline, PlannerChoice, PlannerOptions, Registry, Route,
};

fn root() -> PathBuf {
    Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

#[test]
fn requests_route_to_one_call_or_to_the_planner_with_the_reason() {
    let registry = Registry::load(&root().join("skills"), &root().join("robots")).unwrap();
    let encoder = Encoder::load(
        &Home::from_env().minilm_dir(),
        &burn::prelude::Device::flex(),
    )
    .expect("./run.sh test installs all-MiniLM-L6-v2");
    // Embedding caches go to a home of the test's own.
    let cache = tempfile::tempdir().unwrap();
    let language = Language::calibrate(
        Arc::new(encoder),
        &Home::at(cache.path()),
        &registry.skills.skills,
        &ConformalOptions::default(),
    )
    .unwrap();
    // Routing never loads the planner.
    let planner = LazyPlanner::new(PlannerOptions {
        choice: PlannerChoice::Embedded {
            path: cache.path().join("no-such-model.gguf"),
        },
        examples: 6,
        mode: Default::default(),
    });
    let pipeline = Pipeline {
        registry: &registry,
        language: &language,
        planner: &planner,
    };
    let scene = SceneFile::load(&root().join("scenes/lab.yaml")).unwrap();
    let world = registry.world(&scene);
    let route = |text: &str| pipeline.route(text, &world).unwrap().route;

    let Route::Skill { step } = route("lift the green cube off the table") else {
        panic!("a plain pick is the router's")
    };
    assert_eq!(
        (step.action.as_str(), step.object.as_deref()),
        ("pick_cube", Some("green"))
    );
    // The battery is found by type: naming it asks for nothing more.
    let Route::Skill { step } = route("pick up the battery") else {
        panic!("naming pick_battery's own object is not a second call")
    };
    assert_eq!(step.action, "pick_battery");
    // Every reason a one-call answer cannot run here sends the request to the planner.
    assert!(
        matches!(
            route("pick up a cube"),
            Route::Planner { why: Deferral::MissingArgument { ref skill, .. } } if skill == "pick_cube"
        ),
        "{:?}",
        route("pick up a cube")
    );
    assert!(
        matches!(
            route("set the battery down on its dock"),
            Route::Planner { why: Deferral::Unmet { ref skill, .. } } if skill == "place_battery"
        ),
        "nothing is held in the lab scene: {:?}",
        route("set the battery down on its dock")
    );
    assert!(matches!(
        route("stack the red cube on the blue one"),
        Route::Planner {
            why: Deferral::Router { .. }
        }
    ));
    // An object the scene lacks is refused without the planner (which is not loadable
    // here): planned, it would be done with another cube.
    for missing in ["grab the orange cube", "lift the brown block off the table"] {
        assert!(
            matches!(
                route(missing),
                Route::Planner {
                    why: Deferral::Router {
                        reason: drom_language::PlannerReason::NoSuchObject,
                        ..
                    }
                }
            ),
            "{missing}: {:?}",
            route(missing)
        );
        let scripted = pipeline.script_for(missing, &world).unwrap();
        let refusal = scripted.refusal.expect("refused");
        assert!(refusal.reason.contains("no `"), "{}", refusal.reason);
        assert!(scripted.script.is_none() && scripted.planner.is_none());
    }
    // Another spelling of a cube's id is that cube.
    let Route::Skill { step } = route("Pick up the grey block.") else {
        panic!("grey is gray")
    };
    assert_eq!(step.object.as_deref(), Some("gray"));
    // Words before a cube that are not names of cubes are not judged so.
    for present in [
        "pick up the held cube",
        "pick up the nearest red cube",
        "press the yellow button",
    ] {
        assert!(
            !matches!(
                route(present),
                Route::Planner {
                    why: Deferral::Router {
                        reason: drom_language::PlannerReason::NoSuchObject,
                        ..
                    }
                }
            ),
            "{present}"
        );
    }
    // Words of state are read against the world: near both grab_handle and open_drawer,
    // the request is open_drawer's where the handle is held (grab_handle would change
    // nothing there), and stays the planner's with the hand empty, where open_drawer is
    // ahead of the world rather than done.
    let held = "the handle is held, now open the drawer";
    let holding = drom_planner::semantics::world_where_runnable(
        &world,
        &drom_core::plan::PlanStep {
            action: "open_drawer".into(),
            object: None,
        },
    )
    .unwrap();
    let routed = pipeline.route(held, &holding).unwrap();
    assert!(
        routed.classified.routing.set.len() >= 2,
        "{:?}",
        routed.classified.routing.set
    );
    assert!(
        matches!(routed.route, Route::Skill { ref step } if step.action == "open_drawer"),
        "{:?}",
        routed.route
    );
    assert!(routed.classified.resolved_by_world);
    assert!(
        matches!(route(held), Route::Planner { .. }),
        "{:?}",
        route(held)
    );
    // The planner is asked only now, and its failure to load is an error, not a guess.
    let error = pipeline
        .script_for("stack the red cube on the blue one", &world)
        .unwrap_err();
    assert!(error.to_string().contains("no-such-model.gguf"), "{error}");
}
