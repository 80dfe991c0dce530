//! Clustered conformal prediction (Ding et al. 2023) over skills, as the paper routes.
//!
//! Each skill's utterances are split (seeded) into an *example* set and a held-back
//! *calibration* set. The nonconformity score of a text for a skill is
//! `1 − max cos(text, example)` over that skill's examples; calibration utterances give
//! each skill a score distribution. Skills are clustered by the quantiles of those
//! distributions (k-means on quantile vectors; skills with too few calibration scores
//! share a "null" cluster that uses every score), and every skill takes its cluster's
//! conformal quantile at level α, finite-sample corrected, as its threshold. A query's
//! prediction set holds every skill whose score is within its threshold.
//!
//! Sentence embeddings place antonymous commands side by side ("open the drawer" is
//! nearer "close the drawer" than most rewordings of itself), so a set often holds
//! several skills for a plain single-skill request. A set of several is resolved by a
//! second conformal score, calibrated the same way: the *relative* score
//! `1 − softmax(probe / T)` of the skill among all skills, where the [`Probe`] is a
//! ridge classifier fitted on every skill's utterances, i.e. how much more the query is
//! like this skill than any other. When exactly one member of the set is also within its
//! relative threshold, the request routes to it; otherwise it stays ambiguous. The set
//! itself, and so its coverage, is unchanged.
//!
//! Similarity alone cannot tell "throw the red cube" from "lift the red cube", nor
//! "move the battery to its dock" (pick, then place) from "put the battery on its dock".
//! Skills may list *counter-examples*: requests near them that they must not take alone
//! (their `counter_examples.txt`, and the queries of their multi-step planner examples).
//! A skill whose nearest example is no nearer the query than the nearest counter-example
//! (of any skill) leaves the set, so the request goes on to the planner, which refuses it
//! or plans it. This can only shrink sets: coverage drops by the share of in-scope
//! requests nearer a counter-example than their own skill's examples.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::probe::{Probe, RIDGE};
use crate::{Embedding, LanguageError, cosine};

/// Quantile levels that describe a score distribution for clustering.
const CLUSTER_LEVELS: [f64; 5] = [0.5, 0.6, 0.7, 0.8, 0.9];
const KMEANS_ITERATIONS: usize = 100;

/// Calibration settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ConformalOptions {
    /// Miscoverage level α: an in-scope request misses its skill's set with probability
    /// at most α (on exchangeable data).
    pub alpha: f64,
    /// Share of each skill's utterances held back for calibration.
    pub calibration_fraction: f64,
    /// Seed of the split and of k-means.
    pub seed: u64,
    /// Skills with fewer calibration scores than this go to the null cluster.
    pub min_calibration: usize,
    /// Number of clusters; `None` picks `round(sqrt(eligible skills))`.
    pub n_clusters: Option<usize>,
    /// Score every utterance against all the skill's others (jackknife) and keep every
    /// utterance as an example, instead of a held-back split.
    pub leave_one_out: bool,
    /// Softmax temperature of the relative score (in units of the probe's outputs,
    /// which are near 1 for a query's skill and near −1 for the others).
    pub temperature: f64,
    /// Resolve a set of several skills by the relative score.
    pub resolve: bool,
}

impl Default for ConformalOptions {
    fn default() -> Self {
        ConformalOptions {
            alpha: 0.1,
            calibration_fraction: 0.4,
            seed: 0,
            min_calibration: 5,
            n_clusters: None,
            leave_one_out: false,
            temperature: 0.4,
            resolve: true,
        }
    }
}

/// One skill in the router.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouterSkill {
    /// The skill id.
    pub id: String,
    /// Embeddings a query is compared with.
    pub examples: Vec<Embedding>,
    /// Scores of the held-back utterances.
    pub calibration_scores: Vec<f64>,
    /// Its cluster, `None` for the null cluster.
    pub cluster: Option<usize>,
    /// Its threshold λ_k: a query scoring at most this is in the set.
    pub threshold: f64,
    /// Relative scores of the held-back utterances.
    pub relative_scores: Vec<f64>,
    /// Its cluster for the relative score.
    pub relative_cluster: Option<usize>,
    /// Its relative threshold: resolves a set of several.
    pub relative_threshold: f64,
}

/// A request a skill must not take alone, embedded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CounterExample {
    /// The skill whose `counter_examples.txt` lists it.
    pub skill: String,
    /// The request.
    pub text: String,
    /// Its embedding.
    pub embedding: Embedding,
    /// A multi-step planner example (the planner plans it) rather than a request no
    /// skill serves (the planner refuses it).
    #[serde(default)]
    pub multi_step: bool,
}

/// A counter-example the router does not use: it is nearer one of the skills' own
/// utterances than that utterance's nearest sibling, so it would refuse what the skill
/// says it takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetAside {
    /// The skill whose `counter_examples.txt` lists it.
    pub skill: String,
    /// The counter-example.
    pub text: String,
    /// The skill whose utterance it contradicts.
    pub against_skill: String,
    /// That utterance.
    pub against: String,
    /// A multi-step planner example's query (still the planner's example), not a line of
    /// `counter_examples.txt`.
    #[serde(default)]
    pub multi_step: bool,
}

/// Splits counter-examples into those that refuse none of the skills' own utterances
/// and those that would ([`SetAside`]). An utterance is refused by a counter-example
/// at least as near it as the nearest other utterance of its skill: as a query, it
/// could lose its skill to that counter-example.
pub fn screen_counter_examples(
    utterances: &[(String, Vec<Embedding>, Vec<String>)],
    counter_examples: Vec<CounterExample>,
) -> (Vec<CounterExample>, Vec<SetAside>) {
    let siblings: Vec<Vec<f64>> = utterances
        .iter()
        .map(|(_, embeddings, _)| {
            (0..embeddings.len())
                .map(|i| {
                    max_similarity(
                        &embeddings[i],
                        embeddings
                            .iter()
                            .enumerate()
                            .filter(|(j, _)| *j != i)
                            .map(|(_, e)| e),
                    )
                })
                .collect()
        })
        .collect();
    let mut kept = Vec::with_capacity(counter_examples.len());
    let mut set_aside = Vec::new();
    for counter in counter_examples {
        let refused =
            utterances
                .iter()
                .zip(&siblings)
                .find_map(|((id, embeddings, texts), nearest)| {
                    embeddings
                        .iter()
                        .zip(nearest)
                        .position(|(e, &sibling)| {
                            f64::from(cosine(e, &counter.embedding)) >= sibling
                        })
                        .map(|i| (id.clone(), texts.get(i).cloned().unwrap_or_default()))
                });
        match refused {
            Some((against_skill, against)) => set_aside.push(SetAside {
                skill: counter.skill,
                text: counter.text,
                against_skill,
                against,
                multi_step: counter.multi_step,
            }),
            None => kept.push(counter),
        }
    }
    (kept, set_aside)
}

/// A calibrated router.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Router {
    /// α it was calibrated at.
    pub alpha: f64,
    /// Softmax temperature of the relative score.
    pub temperature: f64,
    /// Whether a set of several is resolved by the relative score.
    pub resolve: bool,
    /// The skills, in the order given.
    pub skills: Vec<RouterSkill>,
    /// Requests no skill nearer than them may take.
    #[serde(default)]
    pub counter_examples: Vec<CounterExample>,
    /// Counter-examples left out because they contradict the skills' own utterances.
    #[serde(default)]
    pub set_aside: Vec<SetAside>,
    /// The classifier behind the relative score; without one (a router built by hand)
    /// the relative score compares the skills' nearest-example similarities.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe: Option<Probe>,
}

/// One skill's verdict on a query.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// The skill.
    pub skill: String,
    /// The query's nonconformity score for it.
    pub score: f64,
    /// The skill's threshold.
    pub threshold: f64,
    /// `score <= threshold`, and no counter-example is at least as near.
    pub in_set: bool,
    /// The counter-example at least as near the query as this skill's nearest example,
    /// when one is and the score is within the threshold: why it is not in the set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub countered_by: Option<String>,
    /// The relative score: `1 − softmax(probe / T)` of this skill among all.
    pub relative_score: f64,
    /// The skill's relative threshold.
    pub relative_threshold: f64,
}

/// Where a request goes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "route", rename_all = "snake_case")]
pub enum Decision {
    /// Exactly one skill fits.
    Skill {
        /// The skill.
        skill: String,
    },
    /// The planner decides: no skill fits (out of scope or a multi-step task) or
    /// several do (ambiguous).
    Planner {
        /// Why.
        reason: PlannerReason,
    },
}

/// Why a request goes to the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerReason {
    /// The prediction set is empty.
    NoSkillFits,
    /// The prediction set has several skills.
    Ambiguous,
    /// One skill fits, but the request asks for more than one call of it: it sequences
    /// actions, or names more objects (or kinds of object) than the skill acts on.
    Compound,
    /// One skill fits, but the text asks a question about the world ("is the drawer
    /// open?") rather than for an action.
    NotARequest,
    /// One skill fits, but the request opens with a word none of that skill's examples
    /// use ("crush the red cube", near `pick_cube`): its action may not be the skill's.
    UnfamiliarAction,
    /// The request names an object the scene does not have ("the orange cube" among
    /// red, blue and green ones): refused, never planned with another object.
    NoSuchObject,
}

impl PlannerReason {
    /// What the reason means, for people.
    pub fn explain(self) -> &'static str {
        match self {
            PlannerReason::NoSkillFits => "no skill fits: out of scope or a multi-step task",
            PlannerReason::Ambiguous => "ambiguous: several skills fit",
            PlannerReason::Compound => {
                "one skill fits, but the request asks for more than one call"
            }
            PlannerReason::NotARequest => "a question about the world, not a request for an action",
            PlannerReason::UnfamiliarAction => {
                "one skill is near, but the request opens with a word its examples never use"
            }
            PlannerReason::NoSuchObject => "the request names an object the scene does not have",
        }
    }
}

/// A routed query: the set, every score against its threshold, the decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Routing {
    /// Skills in the prediction set, best score first.
    pub set: Vec<String>,
    /// Every skill, best score first.
    pub candidates: Vec<Candidate>,
    /// The decision.
    pub decision: Decision,
    /// When a set of several was resolved to one skill by the relative score: the set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resolved_from: Option<Vec<String>>,
}

/// Calibrates a router from every skill's utterance embeddings.
pub fn calibrate(
    skills: &[(String, Vec<Embedding>)],
    options: &ConformalOptions,
) -> Result<Router, LanguageError> {
    let mut splits: Vec<Split> = Vec::with_capacity(skills.len());
    for (id, embeddings) in skills {
        let n = embeddings.len();
        if n < 2 {
            return Err(LanguageError::TooFewUtterances {
                skill: id.clone(),
                n,
                min: 2,
            });
        }
        let n_calibration =
            ((n as f64 * options.calibration_fraction).round() as usize).clamp(1, n - 1);
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ fnv(id));
        for i in (1..n).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        splits.push(if options.leave_one_out {
            Split {
                examples: embeddings.clone(),
                held: (0..n).map(|i| (i, Some(i))).collect(),
            }
        } else {
            Split {
                examples: order[n_calibration..]
                    .iter()
                    .map(|&i| embeddings[i].clone())
                    .collect(),
                held: order[..n_calibration].iter().map(|&i| (i, None)).collect(),
            }
        });
    }
    // The probe learns from every utterance; an utterance is calibrated with the outputs
    // of the probe fitted without it (its row of the closed-form leave-one-out).
    let classes: Vec<&[Embedding]> = skills.iter().map(|(_, e)| e.as_slice()).collect();
    let (probe, held_out_outputs) = Probe::fit(&classes, RIDGE).unzip();
    let offsets: Vec<usize> = skills
        .iter()
        .scan(0, |start, (_, embeddings)| {
            let here = *start;
            *start += embeddings.len();
            Some(here)
        })
        .collect();
    let mut router_skills = Vec::with_capacity(skills.len());
    for (own, ((id, embeddings), split)) in skills.iter().zip(&splits).enumerate() {
        let (calibration_scores, relative_scores): (Vec<f64>, Vec<f64>) = split
            .held
            .iter()
            .map(|&(i, excluded)| {
                let similarity_to = |k: usize| {
                    let skip = if k == own { excluded } else { None };
                    max_similarity(
                        &embeddings[i],
                        splits[k]
                            .examples
                            .iter()
                            .enumerate()
                            .filter(|(j, _)| Some(*j) != skip)
                            .map(|(_, e)| e),
                    )
                };
                // With the probe only the own skill's similarity is needed.
                let relative = match &held_out_outputs {
                    Some(outputs) => {
                        relative_score(&outputs[offsets[own] + i], own, options.temperature)
                    }
                    None => {
                        let all: Vec<f64> = (0..splits.len()).map(similarity_to).collect();
                        relative_score(&all, own, options.temperature)
                    }
                };
                (1.0 - similarity_to(own), relative)
            })
            .unzip();
        router_skills.push(RouterSkill {
            id: id.clone(),
            examples: split.examples.clone(),
            calibration_scores,
            cluster: None,
            threshold: 0.0,
            relative_scores,
            relative_cluster: None,
            relative_threshold: 0.0,
        });
    }
    let scores: Vec<&[f64]> = router_skills
        .iter()
        .map(|s| s.calibration_scores.as_slice())
        .collect();
    let similarity = clustered_thresholds(&scores, options);
    let scores: Vec<&[f64]> = router_skills
        .iter()
        .map(|s| s.relative_scores.as_slice())
        .collect();
    let relative = clustered_thresholds(&scores, options);
    for (skill, ((cluster, threshold), (relative_cluster, relative_threshold))) in router_skills
        .iter_mut()
        .zip(similarity.into_iter().zip(relative))
    {
        skill.cluster = cluster;
        skill.threshold = threshold;
        skill.relative_cluster = relative_cluster;
        skill.relative_threshold = relative_threshold;
    }
    Ok(Router {
        alpha: options.alpha,
        temperature: options.temperature,
        resolve: options.resolve,
        skills: router_skills,
        counter_examples: Vec::new(),
        set_aside: Vec::new(),
        probe,
    })
}

/// One skill's examples, and the utterances scored against them: an index into its
/// utterances and, in leave-one-out, the example that utterance must not be compared with
/// (itself).
struct Split {
    examples: Vec<Embedding>,
    held: Vec<(usize, Option<usize>)>,
}

fn max_similarity<'a>(query: &[f32], examples: impl Iterator<Item = &'a Embedding>) -> f64 {
    f64::from(
        examples
            .map(|e| cosine(query, e))
            .fold(f32::NEG_INFINITY, f32::max),
    )
}

/// `1 − softmax(affinities / T)[own]`: near 0 when skill `own` is clearly the one the
/// query is like (by the probe's outputs, or by the similarities of the skills' nearest
/// examples), near 1 when another skill clearly is.
pub fn relative_score(affinities: &[f64], own: usize, temperature: f64) -> f64 {
    let best = affinities.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let weights: Vec<f64> = affinities
        .iter()
        .map(|s| ((s - best) / temperature).exp())
        .collect();
    1.0 - weights[own] / weights.iter().sum::<f64>()
}

/// `1 − max cos(query, example)`.
pub fn score(query: &[f32], examples: &[Embedding]) -> f64 {
    1.0 - max_similarity(query, examples.iter())
}

impl Router {
    /// The router with these counter-examples, and those set aside (replacing any it had).
    pub fn with_counter_examples(
        mut self,
        counter_examples: Vec<CounterExample>,
        set_aside: Vec<SetAside>,
    ) -> Router {
        self.counter_examples = counter_examples;
        self.set_aside = set_aside;
        self
    }

    /// The prediction set of a query embedding and where it routes.
    pub fn route(&self, query: &[f32]) -> Routing {
        let similarities: Vec<f64> = self
            .skills
            .iter()
            .map(|s| max_similarity(query, s.examples.iter()))
            .collect();
        let nearest_counter = self
            .counter_examples
            .iter()
            .map(|c| (c, f64::from(cosine(query, &c.embedding))))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let affinities = match &self.probe {
            Some(probe) => probe.outputs(query),
            None => similarities.clone(),
        };
        let mut candidates: Vec<Candidate> = self
            .skills
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let score = 1.0 - similarities[i];
                let within = score <= s.threshold;
                let countered_by = nearest_counter
                    .filter(|(_, similarity)| within && *similarity >= similarities[i])
                    .map(|(c, _)| c.text.clone());
                Candidate {
                    skill: s.id.clone(),
                    score,
                    threshold: s.threshold,
                    in_set: within && countered_by.is_none(),
                    countered_by,
                    relative_score: relative_score(&affinities, i, self.temperature),
                    relative_threshold: s.relative_threshold,
                }
            })
            .collect();
        candidates.sort_by(|a, b| a.score.total_cmp(&b.score));
        let set: Vec<String> = candidates
            .iter()
            .filter(|c| c.in_set)
            .map(|c| c.skill.clone())
            .collect();
        let resolved: Vec<&Candidate> = candidates
            .iter()
            .filter(|c| c.in_set && c.relative_score <= c.relative_threshold)
            .collect();
        let (decision, resolved_from) = match (set.as_slice(), resolved.as_slice()) {
            ([one], _) => (Decision::Skill { skill: one.clone() }, None),
            ([], _) => (
                Decision::Planner {
                    reason: PlannerReason::NoSkillFits,
                },
                None,
            ),
            (_, [one]) if self.resolve => (
                Decision::Skill {
                    skill: one.skill.clone(),
                },
                Some(set.clone()),
            ),
            _ => (
                Decision::Planner {
                    reason: PlannerReason::Ambiguous,
                },
                None,
            ),
        };
        Routing {
            set,
            candidates,
            decision,
            resolved_from,
        }
    }
}

/// The conformal quantile: the ⌈(n+1)(1−α)⌉-th smallest score. When that rank exceeds
/// `n` (too few scores for the level) the largest score is used.
pub fn conformal_quantile(scores: &[f64], alpha: f64) -> f64 {
    let mut sorted = scores.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    if n == 0 {
        return 0.0;
    }
    let rank = ((n as f64 + 1.0) * (1.0 - alpha)).ceil() as usize;
    sorted[rank.clamp(1, n) - 1]
}

fn empirical_quantile(sorted: &[f64], level: f64) -> f64 {
    let idx = ((sorted.len() as f64 - 1.0) * level).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// Each skill's cluster and threshold for one score: skills are clustered by the
/// quantiles of their scores, and each takes its cluster's conformal quantile.
fn clustered_thresholds(
    scores: &[&[f64]],
    options: &ConformalOptions,
) -> Vec<(Option<usize>, f64)> {
    let eligible: Vec<usize> = (0..scores.len())
        .filter(|&i| scores[i].len() >= options.min_calibration)
        .collect();
    let features: Vec<[f64; 5]> = eligible
        .iter()
        .map(|&i| {
            let mut sorted = scores[i].to_vec();
            sorted.sort_by(f64::total_cmp);
            CLUSTER_LEVELS.map(|level| empirical_quantile(&sorted, level))
        })
        .collect();
    let k = options
        .n_clusters
        .unwrap_or_else(|| (eligible.len() as f64).sqrt().round() as usize)
        .clamp(1, eligible.len().max(1));
    let labels = kmeans(&features, k, options.seed);
    let mut clusters = vec![None; scores.len()];
    for (&skill, &label) in eligible.iter().zip(&labels) {
        clusters[skill] = Some(label);
    }
    let all_scores: Vec<f64> = scores.iter().flat_map(|s| s.iter().copied()).collect();
    let null_threshold = conformal_quantile(&all_scores, options.alpha);
    let cluster_thresholds: Vec<f64> = (0..k)
        .map(|c| {
            let pooled: Vec<f64> = scores
                .iter()
                .zip(&clusters)
                .filter(|(_, cluster)| **cluster == Some(c))
                .flat_map(|(s, _)| s.iter().copied())
                .collect();
            conformal_quantile(&pooled, options.alpha)
        })
        .collect();
    clusters
        .into_iter()
        .map(|cluster| match cluster {
            Some(c) => (Some(c), cluster_thresholds[c]),
            None => (None, null_threshold),
        })
        .collect()
}

/// Lloyd's k-means with k-means++ seeding; deterministic for a seed.
fn kmeans(points: &[[f64; 5]], k: usize, seed: u64) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    let dist =
        |a: &[f64; 5], b: &[f64; 5]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut centers = vec![points[rng.random_range(0..points.len())]];
    while centers.len() < k {
        let weights: Vec<f64> = points
            .iter()
            .map(|p| {
                centers
                    .iter()
                    .map(|c| dist(p, c))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut pick = rng.random_range(0.0..total);
        let mut chosen = points.len() - 1;
        for (i, w) in weights.iter().enumerate() {
            if pick < *w {
                chosen = i;
                break;
            }
            pick -= w;
        }
        centers.push(points[chosen]);
    }
    let mut labels = vec![0usize; points.len()];
    for _ in 0..KMEANS_ITERATIONS {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let best = (0..centers.len())
                .min_by(|&a, &b| dist(p, &centers[a]).total_cmp(&dist(p, &centers[b])))
                .unwrap_or(0);
            changed |= labels[i] != best;
            labels[i] = best;
        }
        for (c, center) in centers.iter_mut().enumerate() {
            let members: Vec<&[f64; 5]> = points
                .iter()
                .zip(&labels)
                .filter(|(_, l)| **l == c)
                .map(|(p, _)| p)
                .collect();
            if !members.is_empty() {
                *center = std::array::from_fn(|d| {
                    members.iter().map(|m| m[d]).sum::<f64>() / members.len() as f64
                });
            }
        }
        if !changed {
            break;
        }
    }
    labels
}

fn fnv(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unit vectors scattered around a class centre: a synthetic labelled set.
    fn sample(rng: &mut ChaCha8Rng, centre: &[f32], spread: f32) -> Embedding {
        let v: Vec<f32> = centre
            .iter()
            .map(|c| c + spread * rng.random_range(-1.0f32..1.0))
            .collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.into_iter().map(|x| x / norm).collect()
    }

    fn centres(rng: &mut ChaCha8Rng, n: usize, dim: usize) -> Vec<Embedding> {
        (0..n).map(|_| sample(rng, &vec![0.0; dim], 1.0)).collect()
    }

    #[test]
    fn empirical_coverage_is_at_least_one_minus_alpha() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let dim = 32;
        let classes = centres(&mut rng, 8, dim);
        // Classes differ in spread so that clustering has something to find.
        let spreads: Vec<f32> = (0..8).map(|i| 0.08 + 0.03 * (i % 3) as f32).collect();
        let training: Vec<(String, Vec<Embedding>)> = classes
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    format!("s{i}"),
                    (0..60).map(|_| sample(&mut rng, c, spreads[i])).collect(),
                )
            })
            .collect();
        let options = ConformalOptions::default();
        let router = calibrate(&training, &options).unwrap();
        let (mut covered, mut total) = (0usize, 0usize);
        for (i, c) in classes.iter().enumerate() {
            for _ in 0..400 {
                let routing = router.route(&sample(&mut rng, c, spreads[i]));
                covered += usize::from(routing.set.contains(&format!("s{i}")));
                total += 1;
            }
        }
        let coverage = covered as f64 / total as f64;
        assert!(
            coverage >= 1.0 - options.alpha - 0.03,
            "coverage {coverage}"
        );
        assert!(router.skills.iter().any(|s| s.cluster.is_some()));
    }

    #[test]
    fn far_queries_get_an_empty_set_and_close_ones_a_singleton() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let classes = centres(&mut rng, 3, 16);
        let training: Vec<(String, Vec<Embedding>)> = classes
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    format!("s{i}"),
                    (0..30).map(|_| sample(&mut rng, c, 0.05)).collect(),
                )
            })
            .collect();
        let router = calibrate(&training, &ConformalOptions::default()).unwrap();
        let far: Embedding = classes[0].iter().map(|x| -x).collect();
        assert_eq!(
            router.route(&far).decision,
            Decision::Planner {
                reason: PlannerReason::NoSkillFits
            }
        );
        assert_eq!(
            router.route(&classes[1]).decision,
            Decision::Skill { skill: "s1".into() }
        );
    }

    fn skill(id: &str, example: Embedding, threshold: f64, relative_threshold: f64) -> RouterSkill {
        RouterSkill {
            id: id.into(),
            examples: vec![example],
            calibration_scores: Vec::new(),
            cluster: None,
            threshold,
            relative_scores: Vec::new(),
            relative_cluster: None,
            relative_threshold,
        }
    }

    #[test]
    fn a_counter_example_nearer_than_a_skills_examples_takes_it_out_of_the_set() {
        let unit = |y: f32| {
            let n = (1.0 + y * y).sqrt();
            vec![1.0 / n, y / n]
        };
        let router = Router {
            alpha: 0.1,
            temperature: 0.05,
            resolve: true,
            skills: vec![skill("lift", unit(0.0), 0.2, 0.5)],
            counter_examples: Vec::new(),
            set_aside: Vec::new(),
            probe: None,
        };
        let near_the_counter = unit(0.3);
        assert_eq!(
            router.route(&near_the_counter).decision,
            Decision::Skill {
                skill: "lift".into()
            },
            "without counter-examples the query is within the threshold"
        );
        let router = router.with_counter_examples(
            vec![CounterExample {
                skill: "lift".into(),
                text: "throw it".into(),
                embedding: unit(0.4),
                multi_step: false,
            }],
            Vec::new(),
        );
        let routing = router.route(&near_the_counter);
        assert_eq!(
            routing.decision,
            Decision::Planner {
                reason: PlannerReason::NoSkillFits
            }
        );
        assert_eq!(
            routing.candidates[0].countered_by.as_deref(),
            Some("throw it")
        );
        // Nearer the skill's example than the counter-example: still routed.
        assert_eq!(
            router.route(&unit(0.1)).decision,
            Decision::Skill {
                skill: "lift".into()
            }
        );
    }

    #[test]
    fn a_counter_example_that_would_refuse_a_skills_own_utterance_is_set_aside() {
        let unit = |y: f32| {
            let n = (1.0 + y * y).sqrt();
            vec![1.0 / n, y / n]
        };
        let utterances = vec![(
            "lift".to_owned(),
            vec![unit(0.0), unit(0.1), unit(0.5)],
            vec!["lift it".into(), "raise it".into(), "hoist it".into()],
        )];
        let counter = |text: &str, y: f32| CounterExample {
            skill: "lift".into(),
            text: text.into(),
            embedding: unit(y),
            multi_step: false,
        };
        // "hoist it" (0.5) is 0.4 from its nearest sibling; a counter-example at 0.6 is
        // nearer it than that, one at 1.5 is not nearer any utterance than its sibling.
        let (kept, set_aside) = screen_counter_examples(
            &utterances,
            vec![counter("shove it", 0.6), counter("throw it", 1.5)],
        );
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].text, "throw it");
        assert_eq!(set_aside.len(), 1);
        assert_eq!(set_aside[0].text, "shove it");
        assert_eq!(set_aside[0].against, "hoist it");
    }

    #[test]
    fn a_set_of_several_resolves_to_the_one_member_within_its_relative_threshold() {
        let unit = |y: f32| {
            let n = (1.0 + y * y).sqrt();
            vec![1.0 / n, y / n]
        };
        let mut router = Router {
            alpha: 0.1,
            temperature: 0.05,
            resolve: true,
            skills: vec![
                skill("open", unit(0.2), 0.1, 0.5),
                skill("close", unit(-0.2), 0.1, 0.5),
            ],
            counter_examples: Vec::new(),
            set_aside: Vec::new(),
            probe: None,
        };
        // Both are within 0.1 of the query, but it is much nearer `open`.
        let query = unit(0.15);
        let routing = router.route(&query);
        assert_eq!(routing.set.len(), 2);
        assert_eq!(
            routing.decision,
            Decision::Skill {
                skill: "open".into()
            }
        );
        assert_eq!(
            routing.resolved_from,
            Some(vec!["open".into(), "close".into()])
        );
        // Halfway between, neither is clearly nearer: still ambiguous.
        let halfway = router.route(&unit(0.0));
        assert_eq!(
            halfway.decision,
            Decision::Planner {
                reason: PlannerReason::Ambiguous
            }
        );
        assert_eq!(halfway.resolved_from, None);
        router.resolve = false;
        assert_eq!(
            router.route(&query).decision,
            Decision::Planner {
                reason: PlannerReason::Ambiguous
            }
        );
    }

    #[test]
    fn the_relative_score_follows_the_probe_over_a_stray_example() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let axis = |i: usize| -> Embedding { (0..8).map(|d| f32::from(d == i)).collect() };
        let toward = |from: &Embedding, to: &Embedding, t: f32| -> Embedding {
            let v: Vec<f32> = from.iter().zip(to).map(|(a, b)| a + t * b).collect();
            let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.into_iter().map(|x| x / n).collect()
        };
        let mut lift: Vec<Embedding> = (0..30).map(|_| sample(&mut rng, &axis(0), 0.3)).collect();
        let mut press: Vec<Embedding> = (0..30).map(|_| sample(&mut rng, &axis(1), 0.3)).collect();
        // One of `press`'s examples strays into `lift`'s region.
        let query = toward(&axis(0), &axis(2), 0.35);
        press.push(toward(&axis(0), &axis(2), 0.3));
        lift.retain(|e| cosine(e, &query) < cosine(&press[30], &query));
        let skills = vec![("lift".to_owned(), lift), ("press".to_owned(), press)];
        let mut router = calibrate(&skills, &ConformalOptions::default()).unwrap();
        assert!(router.probe.is_some());
        let relative = |router: &Router| {
            let routing = router.route(&query);
            let of = |id: &str| {
                routing
                    .candidates
                    .iter()
                    .find(|c| c.skill == id)
                    .map(|c| c.relative_score)
                    .unwrap()
            };
            (of("lift"), of("press"))
        };
        let (lift_score, press_score) = relative(&router);
        assert!(lift_score < press_score, "{lift_score} {press_score}");
        // By the nearest examples alone, the stray example would win.
        router.probe = None;
        let (lift_score, press_score) = relative(&router);
        assert!(lift_score > press_score, "{lift_score} {press_score}");
    }

    #[test]
    fn relative_score_is_low_for_the_clearly_nearest_skill() {
        let similarities = [0.9, 0.6, 0.5];
        assert!(relative_score(&similarities, 0, 0.05) < 0.01);
        assert!(relative_score(&similarities, 1, 0.05) > 0.99);
        let tied = relative_score(&[0.8, 0.8], 0, 0.05);
        assert!((tied - 0.5).abs() < 1e-12);
    }

    #[test]
    fn conformal_quantile_is_finite_sample_corrected() {
        let scores: Vec<f64> = (1..=9).map(f64::from).collect();
        // ⌈(9 + 1)(1 − 0.1)⌉ = 9: the largest; at α = 0.5, ⌈5⌉ = 5.
        assert_eq!(conformal_quantile(&scores, 0.1), 9.0);
        assert_eq!(conformal_quantile(&scores, 0.5), 5.0);
    }

    #[test]
    fn a_skill_with_one_utterance_is_refused_by_name() {
        let err = calibrate(
            &[("wave".into(), vec![vec![1.0, 0.0]])],
            &ConformalOptions::default(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("`wave` has 1 utterance"), "{err}");
    }
}
