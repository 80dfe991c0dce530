//! The release checkpoint shipped in `models/diffusion/release/` is the one for the
//! bundled skills as they are: a change to a skill's motion (demos, `skill.yaml`) without
//! retraining fails here; a change to its wording does not.

use drom_core::hash::hash_bytes;

use crate::{bundled, root};

#[test]
fn the_shipped_model_is_trained_on_every_bundled_skill_as_it_moves_now() {
    let dir = root().join("models/diffusion/release");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let (_, skills) = bundled();
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    let trained: Vec<(&str, &str)> = manifest["skills"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["id"].as_str().unwrap(),
                s["folder_hash"].as_str().unwrap(),
            )
        })
        .collect();
    let stale: Vec<&str> = skills
        .skills
        .iter()
        .filter(|s| !trained.contains(&(s.spec.id.0.as_str(), s.motion_hash.as_str())))
        .map(|s| s.spec.id.0.as_str())
        .collect();
    assert!(
        stale.is_empty() && trained.len() == skills.skills.len(),
        "models/diffusion/release is stale for {stale:?} ({} skills trained, {} bundled): \
         retrain it (README, \"The shipped model\") and commit the new checkpoint",
        trained.len(),
        skills.skills.len()
    );
    // The weights are the ones the manifest was written with.
    let weights = std::fs::read(dir.join("model.safetensors")).unwrap();
    assert_eq!(
        manifest["weights_sha256"].as_str(),
        Some(hash_bytes(&weights).as_str())
    );
}
