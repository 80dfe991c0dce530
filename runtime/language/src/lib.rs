//! Language: from a request in plain words to one skill, or to the planner.
//!
//! - [`Encoder`]: all-MiniLM-L6-v2 in burn (6-layer BERT, mean pooling, L2
//!   normalisation; what sentence-transformers computes) with the `tokenizers` crate,
//!   loaded from the real `model.safetensors` and `tokenizer.json`.
//! - [`calibrate`] / [`Router`]: clustered conformal prediction over the skills'
//!   utterances (paper §3.2.1): a query's prediction set, its scores against every
//!   skill's threshold, and the [`Decision`] (one skill, or the planner).
//! - [`extract_argument`]: the object a single-skill request names, or why none.
//! - [`classify`]: route, then the [`Guards`] that send a request the router gave one
//!   skill to the planner (a question, a compound request, a foreign action), then the
//!   arguments.
//! - [`embed_requests`]: requests and utterances embedded as the router compares them
//!   ([`routing_text`]: the courtesy around the command left out).
//!
//! ```no_run
//! use drom_language::{Encoder, default_model_dir};
//!
//! let device = burn::prelude::Device::flex();
//! let encoder = Encoder::load(&default_model_dir("cache".as_ref()), &device).unwrap();
//! let e = encoder.encode(&["open the drawer"]).unwrap();
//! assert_eq!(e[0].len(), 384);
//! ```
#![warn(missing_docs)]

mod args;
mod conformal;
mod encoder;
mod error;
mod ground;
mod guard;
mod model;
mod probe;
mod skills;
mod weights;
mod wording;

pub use args::{Argument, extract_argument};
pub use conformal::{
    Candidate, ConformalOptions, CounterExample, Decision, PlannerReason, Router, RouterSkill,
    Routing, SetAside, calibrate, conformal_quantile, relative_score, score,
    screen_counter_examples,
};
pub use encoder::{
    EMBEDDING_DIM, Embedding, Encoder, MAX_TOKENS, MODEL_PACKAGE, cosine, default_model_dir,
};
pub use error::LanguageError;
pub use ground::{Grounded, NoSuchObject, ground, respell};
pub use guard::{Classified, Guard, Guards, arguments, asks_rather_than_requests, classify};
pub use model::{MiniLm, MiniLmConfig, Products};
pub use probe::Probe;
pub use skills::{embed_counter_examples, embed_requests, embed_utterances, router_for, words};
pub use wording::routing_text;
