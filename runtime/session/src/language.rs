//! MiniLM and the router, loaded once: the router's classification and the planner's
//! guide (example ranking and scope check) come from the same calibration.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use drom_core::SceneObject;
use drom_core::skill::{Skill, SkillSet};
use drom_language::{
    Classified, ConformalOptions, Encoder, Guards, Router, classify, conformal_quantile, router_for,
};
use drom_planner::Guide;
use drom_planner::prompt::Example;

use crate::{Home, SessionError};

/// Miscoverage of the planner's scope check: the share of in-scope phrasings it may refuse.
pub const SCOPE_ALPHA: f64 = 0.02;

/// The cubes of the paper's Franka prompt: the objects a request may name when routing
/// without a scene (`drom classify`, `drom eval language`), until perception reports one.
pub const DEFAULT_OBJECTS: &[&str] = &["red", "blue", "green", "black", "purple", "gray", "yellow"];

/// Cubes called `ids`, at the origin: the objects a request may name without a scene.
pub fn named_cubes(ids: &[String]) -> Vec<drom_core::SceneObject> {
    ids.iter()
        .map(|id| drom_core::SceneObject {
            id: drom_core::ObjectId(id.clone()),
            kind: "cube".to_string(),
            pose: drom_core::ObjectPose {
                position: [0.0; 3],
                yaw_rad: 0.0,
            },
        })
        .collect()
}

/// The encoder, the calibrated router and what depends on them.
///
/// As the planner's [`Guide`] it orders few-shot examples by similarity to the request
/// and refuses a request out of scope: when its best conformal score over every skill
/// (1 − max cosine to the skill's utterances) and over the plan examples' queries is
/// above the `1 −` [`SCOPE_ALPHA`] conformal quantile of the skills' own calibration
/// scores, or when a skill's counter-example is at least as near.
pub struct Language {
    /// all-MiniLM-L6-v2, shared between generations of a session.
    pub encoder: Arc<Encoder>,
    /// The clustered conformal router over the skills' utterances.
    pub router: Router,
    /// The deferral rules' per-skill data.
    pub guards: Guards,
    scope_threshold: f64,
    cache: Mutex<BTreeMap<String, Vec<f32>>>,
}

impl Language {
    /// Loads MiniLM from `home` and calibrates a router over `skills` with `options`.
    pub fn open(
        home: &Home,
        skills: &[Skill],
        options: &ConformalOptions,
    ) -> Result<Language, SessionError> {
        let encoder = Encoder::load(&home.minilm_dir(), &burn::prelude::Device::flex())?;
        Language::calibrate(Arc::new(encoder), home, skills, options)
    }

    /// Calibrates a router over `skills` with an encoder already loaded (embeddings are
    /// cached under `home`).
    pub fn calibrate(
        encoder: Arc<Encoder>,
        home: &Home,
        skills: &[Skill],
        options: &ConformalOptions,
    ) -> Result<Language, SessionError> {
        let router = router_for(skills, &encoder, home.path(), options)?;
        Ok(Language::new(encoder, router, skills))
    }

    /// The language stack of an already calibrated `router` over `skills`.
    pub fn new(encoder: Arc<Encoder>, router: Router, skills: &[Skill]) -> Language {
        let pooled: Vec<f64> = router
            .skills
            .iter()
            .flat_map(|s| s.calibration_scores.iter().copied())
            .collect();
        Language {
            scope_threshold: conformal_quantile(&pooled, SCOPE_ALPHA),
            guards: Guards::new(skills),
            encoder,
            router,
            cache: Mutex::new(BTreeMap::new()),
        }
    }

    /// Routes `text`, applies the deferral rules and extracts the routed skill's
    /// arguments from `objects` (the scene's).
    pub fn classify(
        &self,
        skills: &SkillSet,
        objects: &[SceneObject],
        text: &str,
    ) -> Result<Classified, SessionError> {
        Ok(classify(
            skills,
            &self.guards,
            &self.encoder,
            &self.router,
            objects,
            text,
        )?)
    }

    /// `text` with each word that is another spelling of one of `objects`' ids (`grey`
    /// for `gray`, by [`drom_language::ground`]) written as the id: what the router
    /// reads, and so what the planner is given.
    pub fn respell(
        &self,
        skills: &SkillSet,
        objects: &[SceneObject],
        text: &str,
    ) -> Result<String, SessionError> {
        Ok(drom_language::ground(skills, &self.encoder, objects, text)?.respelled(text))
    }

    /// Embeddings of the request and of every example query, cached: the scope check and
    /// the ranking of one request share them, and example queries repeat across requests.
    fn embed(&self, request: &str, examples: &[Example]) -> Option<(Vec<f32>, Vec<Vec<f32>>)> {
        let mut cache = self.cache.lock().ok()?;
        let mut missing: Vec<&str> = Vec::new();
        for text in examples.iter().map(|e| e.query.as_str()).chain([request]) {
            if !cache.contains_key(text) && !missing.contains(&text) {
                missing.push(text);
            }
        }
        if !missing.is_empty() {
            let embeddings = drom_language::embed_requests(&self.encoder, &missing).ok()?;
            for (text, embedding) in missing.iter().zip(embeddings) {
                cache.insert((*text).to_string(), embedding);
            }
        }
        let request = cache.get(request)?.clone();
        let examples = examples
            .iter()
            .map(|e| cache.get(&e.query).cloned().unwrap_or_default())
            .collect();
        Some((request, examples))
    }
}

/// The cosine of two unit vectors, summed in f64.
fn cosine(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x * y)).sum()
}

impl Guide for Language {
    fn rank(&self, request: &str, examples: &[Example]) -> Vec<usize> {
        let Some((request, embedded)) = self.embed(request, examples) else {
            return (0..examples.len()).collect();
        };
        let mut scored: Vec<(f64, usize)> = embedded
            .iter()
            .enumerate()
            .map(|(index, e)| (cosine(e, &request), index))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored.into_iter().map(|(_, index)| index).collect()
    }

    fn out_of_scope(&self, request: &str, examples: &[Example]) -> Option<String> {
        let (embedding, embedded) = self.embed(request, examples)?;
        let routing = self.router.route(&embedding);
        let skill_best = routing
            .candidates
            .iter()
            .min_by(|a, b| a.score.total_cmp(&b.score))
            .map(|c| (c.score, c.skill.clone()))?;
        // Refusal examples say what is out of scope; only plan examples count here.
        let example_best = embedded
            .iter()
            .zip(examples)
            .filter(|(_, e)| !e.answer.contains("\"refusal\""))
            .map(|(e, example)| (1.0 - cosine(e, &embedding), example.query.clone()))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let (best, nearest) = match example_best {
            Some(example) if example.0 < skill_best.0 => {
                (example.0, format!("example \"{}\"", example.1))
            }
            _ => (skill_best.0, format!("skill `{}`", skill_best.1)),
        };
        if best > self.scope_threshold {
            return Some(format!(
                "out of scope: the nearest thing I know ({nearest}) scores {best:.3}, above the scope threshold {:.3}",
                self.scope_threshold
            ));
        }
        // A request a skill lists as out of scope, at least as near as anything it does.
        let refusal = self
            .router
            .counter_examples
            .iter()
            .filter(|c| !c.multi_step)
            .map(|c| (1.0 - cosine(&c.embedding, &embedding), c))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        (refusal.0 <= best).then(|| {
            format!(
                "out of scope: as near `{}`'s counter-example \"{}\" ({:.3}) as the nearest thing I do ({nearest}, {best:.3})",
                refusal.1.skill, refusal.1.text, refusal.0
            )
        })
    }
}
