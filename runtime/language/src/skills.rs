//! Embedding the skills' utterances (cached by content hash) and calibrating on them.

use std::path::{Path, PathBuf};

use drom_core::skill::Skill;
use sha2::{Digest, Sha256};

use crate::{
    ConformalOptions, CounterExample, Embedding, Encoder, LanguageError, Router, calibrate,
    routing_text, screen_counter_examples,
};

/// Changes when the text embedded for a line changes ([`routing_text`]), so that cached
/// embeddings of the old texts are not reused.
const WORDING_VERSION: &[u8] = b"routing-text-2";

/// Sentences embedded per forward pass when calibrating.
const BATCH: usize = 32;

/// Each skill's utterance embeddings ([`embed_requests`]), from `cache_dir` when the
/// utterances are unchanged (the file name carries a hash of the model and the text),
/// else computed and stored.
pub fn embed_utterances(
    skills: &[Skill],
    encoder: &Encoder,
    cache_dir: &Path,
) -> Result<Vec<(String, Vec<Embedding>)>, LanguageError> {
    let dir = cache_dir.join("language").join("utterances");
    skills
        .iter()
        .map(|skill| {
            let id = skill.spec.id.0.clone();
            let embeddings = embed_cached(&dir, &id, &skill.utterances, encoder)?;
            Ok((id, embeddings))
        })
        .collect()
}

/// Every skill's counter-examples, embedded (cached as the utterances are): the lines of
/// its `counter_examples.txt`, then the queries of its planner examples of two steps or
/// more, which the skill's author says need more than the one skill.
pub fn embed_counter_examples(
    skills: &[Skill],
    encoder: &Encoder,
    cache_dir: &Path,
) -> Result<Vec<CounterExample>, LanguageError> {
    let dir = cache_dir.join("language").join("counter_examples");
    let mut out = Vec::new();
    for skill in skills {
        let id = &skill.spec.id.0;
        let multi_step: Vec<String> = skill
            .spec
            .planner_examples
            .iter()
            .filter(|example| example.plan.len() >= 2)
            .map(|example| example.query.clone())
            .collect();
        for (texts, key, multi_step) in [
            (&skill.counter_examples, id.clone(), false),
            (&multi_step, format!("{id}-plans"), true),
        ] {
            if texts.is_empty() {
                continue;
            }
            let embeddings = embed_cached(&dir, &key, texts, encoder)?;
            out.extend(
                texts
                    .iter()
                    .zip(embeddings)
                    .map(|(text, embedding)| CounterExample {
                        skill: id.clone(),
                        text: text.clone(),
                        embedding,
                        multi_step,
                    }),
            );
        }
    }
    Ok(out)
}

/// The words of a text as the router compares them: runs of letters, lower case.
pub fn words(text: &str) -> impl Iterator<Item = String> + '_ {
    text.split(|c: char| !c.is_alphabetic())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
}

fn embed_cached(
    dir: &Path,
    id: &str,
    texts: &[String],
    encoder: &Encoder,
) -> Result<Vec<Embedding>, LanguageError> {
    let path = cache_path(dir, id, texts);
    let cached: Option<Vec<Embedding>> = std::fs::read(&path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .filter(|e: &Vec<Embedding>| e.len() == texts.len());
    if let Some(embeddings) = cached {
        return Ok(embeddings);
    }
    let texts: Vec<&str> = texts.iter().map(String::as_str).collect();
    let embeddings = embed_requests(encoder, &texts)?;
    store(&path, &embeddings)?;
    Ok(embeddings)
}

/// Embeds requests (or utterances, or counter-examples) as the router compares them:
/// each as its [`routing_text`], in batches.
///
/// ```no_run
/// # let encoder = drom_language::Encoder::load("model".as_ref(), &burn::prelude::Device::flex()).unwrap();
/// let both = drom_language::embed_requests(&encoder, &["Could you open the drawer?", "open the drawer"]).unwrap();
/// assert_eq!(both[0], both[1]);
/// ```
pub fn embed_requests(encoder: &Encoder, texts: &[&str]) -> Result<Vec<Embedding>, LanguageError> {
    let cores: Vec<String> = texts.iter().map(|t| routing_text(t)).collect();
    let cores: Vec<&str> = cores.iter().map(String::as_str).collect();
    encoder.encode_all(&cores, BATCH)
}

/// Embeds (or loads) every skill's utterances and counter-examples and calibrates a
/// router on them; counter-examples that would refuse a skill's own utterance are set
/// aside (`Router::set_aside`).
pub fn router_for(
    skills: &[Skill],
    encoder: &Encoder,
    cache_dir: &Path,
    options: &ConformalOptions,
) -> Result<Router, LanguageError> {
    let utterances = embed_utterances(skills, encoder, cache_dir)?;
    let router = calibrate(&utterances, options)?;
    let with_texts: Vec<(String, Vec<Embedding>, Vec<String>)> = utterances
        .into_iter()
        .zip(skills)
        .map(|((id, embeddings), skill)| (id, embeddings, skill.utterances.clone()))
        .collect();
    let (kept, set_aside) = screen_counter_examples(
        &with_texts,
        embed_counter_examples(skills, encoder, cache_dir)?,
    );
    Ok(router.with_counter_examples(kept, set_aside))
}

fn cache_path(dir: &Path, id: &str, utterances: &[String]) -> PathBuf {
    let mut hasher = Sha256::new();
    hasher.update(crate::encoder::MODEL_SHA256.as_bytes());
    hasher.update(WORDING_VERSION);
    for u in utterances {
        hasher.update(u.as_bytes());
        hasher.update([0u8]);
    }
    let key: String = hasher
        .finalize()
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect();
    dir.join(format!("{id}-{key}.json"))
}

fn store(path: &Path, embeddings: &[Embedding]) -> Result<(), LanguageError> {
    let bytes = serde_json::to_vec(embeddings).map_err(|e| LanguageError::Io {
        path: path.to_path_buf(),
        action: "cannot serialise",
        source: std::io::Error::other(e),
    })?;
    Ok(drom_core::fs::atomic_write(path, &bytes)?)
}
