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
    // The planner is asked only now, and its failure to load is an error, not a guess.
    let error = pipeline
        .script_for("stack the red cube on the blue one", &world)
        .unwrap_err();
    assert!(error.to_string().contains("no-such-model.gguf"), "{error}");
}
