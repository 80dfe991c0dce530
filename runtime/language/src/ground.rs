//! Arguments grounded in the scene: a request that names an object of an argument's kind
//! the scene does not have ("grab the orange cube" among red, blue and green cubes) is
//! no skill's call, however near its words are to the skill's examples.
//!
//! Everything here comes from the skills' own files and the scene:
//! - the *nouns* of a kind are the kind's name and the words the skills' utterances put
//!   right after one of the scene's objects of that kind ("red cube", "blue block",
//!   "green one");
//! - the *modifiers* of a kind are the words those utterances put before one of its nouns
//!   that are not object ids ("the", "held", "another");
//! - a word before a noun that is neither an id nor a modifier names an object when
//!   MiniLM places it as near one of the scene's ids of that kind as the two least alike
//!   of those ids are to each other. Among the bundled scene's seven colours the least
//!   alike pair (purple, yellow) is at cosine 0.55; orange, brown, crimson and violet
//!   reach 0.59–0.67 to their nearest colour, and small, top, heavy, second or nearest
//!   at most 0.48.

use std::collections::{BTreeMap, BTreeSet};

use drom_core::SceneObject;
use drom_core::skill::{SkillSet, SlotRole};

use crate::{Encoder, LanguageError, cosine};

/// An object a request names that the scene does not have.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoSuchObject {
    /// The word that names it (`orange`).
    pub word: String,
    /// The noun it qualifies (`cube`).
    pub noun: String,
    /// Its kind (`cube`).
    pub kind: String,
    /// The scene's objects of that kind.
    pub present: Vec<String>,
}

impl std::fmt::Display for NoSuchObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the scene has no `{} {}` (its objects of kind {}: {})",
            self.word,
            self.noun,
            self.kind,
            self.present.join(", ")
        )
    }
}

/// The nouns and known modifiers of each argument kind, for the ids of `objects`.
fn phrases(
    skills: &SkillSet,
    objects: &[SceneObject],
) -> BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> {
    let ids: BTreeSet<String> = objects.iter().map(|o| o.id.0.to_lowercase()).collect();
    let mut out: BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> = BTreeMap::new();
    for skill in &skills.skills {
        for slot in skill
            .spec
            .objects
            .iter()
            .filter(|s| s.role == SlotRole::Parameter)
        {
            let of_kind: BTreeSet<String> = objects
                .iter()
                .filter(|o| o.kind == slot.kind)
                .map(|o| o.id.0.to_lowercase())
                .collect();
            let (nouns, modifiers) = out.entry(slot.kind.clone()).or_default();
            nouns.insert(slot.kind.to_lowercase());
            let lines: Vec<Vec<String>> = skill
                .utterances
                .iter()
                .map(|u| crate::words(u).collect())
                .collect();
            for words in &lines {
                for pair in words.windows(2) {
                    if of_kind.contains(&pair[0]) && !ids.contains(&pair[1]) {
                        nouns.insert(singular(&pair[1]));
                    }
                }
            }
            for words in &lines {
                for pair in words.windows(2) {
                    if nouns.contains(&singular(&pair[1])) && !ids.contains(&pair[0]) {
                        modifiers.insert(pair[0].clone());
                    }
                }
            }
        }
    }
    out
}

fn singular(word: &str) -> String {
    word.strip_suffix('s')
        .filter(|stem| stem.len() >= 3)
        .unwrap_or(word)
        .to_owned()
}

/// What the words of a request before a noun of an argument kind say of the scene.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Grounded {
    /// Words that are another spelling of one of the scene's ids (`grey` for `gray`):
    /// nearer it, by MiniLM, than any two distinct ids are to each other.
    pub aliases: Vec<(String, String)>,
    /// The first object named that the scene lacks, if one is.
    pub missing: Option<NoSuchObject>,
}

impl Grounded {
    /// `text` with each alias written as the id it spells.
    pub fn respelled(&self, text: &str) -> String {
        self.aliases
            .iter()
            .fold(text.to_owned(), |text, (word, id)| respell(&text, word, id))
    }
}

/// Grounds the words of `text` that qualify a noun of an argument kind ("the orange
/// cube") in the scene's `objects`. A word that is no id and no modifier the skills'
/// utterances use is, by its MiniLM similarity to the ids of that kind: another
/// spelling of the nearest id, when nearer it than the two most alike ids are to each
/// other; an object the scene lacks, when as near one of the ids as the two least alike
/// ids are to each other; otherwise no name (`small`, `nearest`). A kind with fewer than
/// two objects in the scene gives nothing to compare with and is not judged.
pub fn ground(
    skills: &SkillSet,
    encoder: &Encoder,
    objects: &[SceneObject],
    text: &str,
) -> Result<Grounded, LanguageError> {
    let words: Vec<String> = crate::words(text).collect();
    let ids: BTreeSet<String> = objects.iter().map(|o| o.id.0.to_lowercase()).collect();
    let mut grounded = Grounded::default();
    for (kind, (nouns, modifiers)) in phrases(skills, objects) {
        let mut candidates: Vec<(&str, &str)> = words
            .windows(2)
            .filter(|pair| nouns.contains(&singular(&pair[1])))
            .map(|pair| (pair[0].as_str(), pair[1].as_str()))
            .filter(|(word, _)| {
                word.chars().count() >= 3 && !ids.contains(*word) && !modifiers.contains(*word)
            })
            .collect();
        candidates.dedup();
        let present: Vec<String> = objects
            .iter()
            .filter(|o| o.kind == kind)
            .map(|o| o.id.0.clone())
            .collect();
        if candidates.is_empty() || present.len() < 2 {
            continue;
        }
        let texts: Vec<&str> = present
            .iter()
            .map(String::as_str)
            .chain(candidates.iter().map(|(word, _)| *word))
            .collect();
        let embeddings = encoder.encode(&texts)?;
        let (named, asked) = embeddings.split_at(present.len());
        let pairs: Vec<f32> = named
            .iter()
            .enumerate()
            .flat_map(|(i, a)| named[i + 1..].iter().map(move |b| cosine(a, b)))
            .collect();
        let least_alike = pairs.iter().copied().fold(f32::INFINITY, f32::min);
        let most_alike = pairs.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for ((word, noun), embedding) in candidates.iter().zip(asked) {
            let Some((nearest, similarity)) = present
                .iter()
                .zip(named)
                .map(|(id, e)| (id, cosine(embedding, e)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
            else {
                continue;
            };
            // Another spelling is near in meaning and in letters: `grey` is `gray`,
            // `white` (as near `black` in MiniLM) is not.
            if similarity > most_alike && is_respelling(word, nearest) {
                grounded.aliases.push(((*word).to_owned(), nearest.clone()));
            } else if similarity >= least_alike && grounded.missing.is_none() {
                grounded.missing = Some(NoSuchObject {
                    word: (*word).to_owned(),
                    noun: (*noun).to_owned(),
                    kind: kind.clone(),
                    present: present.clone(),
                });
            }
        }
    }
    Ok(grounded)
}

/// Whether `word` could be another spelling of `id`: at most one edit (insertion,
/// deletion, substitution or swap of neighbours) per four letters, and at least one.
fn is_respelling(word: &str, id: &str) -> bool {
    let a: Vec<char> = word.to_lowercase().chars().collect();
    let b: Vec<char> = id.to_lowercase().chars().collect();
    // Optimal string alignment distance.
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut best = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                best = best.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = best;
        }
    }
    d[a.len()][b.len()] <= (b.len() / 4).max(1)
}

/// `text` with every whole-word `word` (any case) written `id`.
pub fn respell(text: &str, word: &str, id: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find(|c: char| c.is_alphabetic()) {
        out.push_str(&rest[..start]);
        rest = &rest[start..];
        let end = rest
            .find(|c: char| !c.is_alphabetic())
            .unwrap_or(rest.len());
        let token = &rest[..end];
        out.push_str(if token.eq_ignore_ascii_case(word) {
            id
        } else {
            token
        });
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn skills() -> SkillSet {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let robots = drom_core::robot::load_robots(&root.join("robots"));
        drom_core::skill::load_skills(&root.join("skills"), &robots)
    }

    fn cubes(ids: &[&str]) -> Vec<SceneObject> {
        ids.iter()
            .map(|id| SceneObject {
                id: drom_core::ObjectId(id.to_string()),
                kind: "cube".to_string(),
                pose: drom_core::ObjectPose {
                    position: [0.0; 3],
                    yaw_rad: 0.0,
                },
            })
            .collect()
    }

    #[test]
    fn nouns_and_modifiers_come_from_the_utterances() {
        let objects = cubes(&["red", "blue", "green", "black", "purple", "gray", "yellow"]);
        let phrases = phrases(&skills(), &objects);
        let (nouns, modifiers) = &phrases["cube"];
        for noun in ["cube", "block", "one"] {
            assert!(nouns.contains(noun), "{noun}: {nouns:?}");
        }
        assert!(modifiers.contains("the"), "{modifiers:?}");
        assert!(!modifiers.contains("red"), "{modifiers:?}");
    }

    #[test]
    fn a_respelled_word_keeps_the_rest_of_the_text() {
        assert_eq!(
            respell("Pick up the Grey block, grey!", "grey", "gray"),
            "Pick up the gray block, gray!"
        );
        assert_eq!(respell("greyhound", "grey", "gray"), "greyhound");
    }

    #[test]
    fn another_spelling_is_near_in_letters_too() {
        assert!(is_respelling("grey", "gray"));
        assert!(
            is_respelling("bleu", "blue"),
            "a swap of neighbours is one edit"
        );
        assert!(is_respelling("purpel", "purple"));
        assert!(!is_respelling("white", "black"));
        assert!(!is_respelling("crimson", "red"));
    }
}
