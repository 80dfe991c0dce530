//! Language: from a request in plain words to one skill, or to the planner.
//!
//! - [`Encoder`]: all-MiniLM-L6-v2 in burn (6-layer BERT, mean pooling, L2
//!   normalisation; what sentence-transformers computes) with the `tokenizers` crate,
//!   loaded from the real `model.safetensors` and `tokenizer.json`.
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

mod encoder;
mod error;
mod model;
mod weights;

pub use encoder::{
    EMBEDDING_DIM, Embedding, Encoder, MAX_TOKENS, MODEL_PACKAGE, cosine, default_model_dir,
};
pub use error::LanguageError;
pub use model::{MiniLm, MiniLmConfig};
