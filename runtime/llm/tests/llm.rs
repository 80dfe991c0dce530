//! The real embedded model, end to end (installed by `./run.sh test`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use std::path::PathBuf;

use drom_llm::{LlmError, LoadOptions, LocalLlm, Request};

fn model_path() -> PathBuf {
    if let Ok(path) = std::env::var("DROM_LLM_MODEL") {
        return PathBuf::from(path);
    }
    let home = std::env::var("DROM_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(std::env::var("HOME").unwrap_or_default()).join(".cache/drom")
        });
    home.join("models/llm/gemma-3-270m-q4_k_m.gguf")
}

#[test]
fn a_grammar_confines_the_output_and_the_prompt_cache_is_reused() {
    let llm = LocalLlm::load(
        &model_path(),
        LoadOptions {
            n_ctx: 1024,
            threads: 0,
        },
    )
    .expect("the bundled model is installed by ./run.sh test");
    assert!(llm.info().n_params > 100_000_000, "{:?}", llm.info());
    let ask = |question: &str| Request {
        messages: vec![
            (
                "system".to_string(),
                "You answer with one colour.".to_string(),
            ),
            ("user".to_string(), question.to_string()),
        ],
        grammar: Some(r#"root ::= "red" | "green" | "blue""#.to_string()),
        max_tokens: 8,
        sampling: None,
    };
    let first = llm.generate(ask("What colour is the sky?")).unwrap();
    assert!(
        ["red", "green", "blue"].contains(&first.text.as_str()),
        "{first:?}"
    );
    assert!(!first.truncated);
    let again = llm.generate(ask("What colour is the sky?")).unwrap();
    assert_eq!(again.text, first.text, "greedy decoding is deterministic");
    assert!(again.cached_tokens + 1 >= again.prompt_tokens, "{again:?}");
    let other = llm.generate(ask("What colour is grass?")).unwrap();
    assert!(
        other.cached_tokens > 5 && other.cached_tokens < other.prompt_tokens,
        "{other:?}"
    );
}

#[test]
fn a_missing_model_says_how_to_install_it() {
    let error = LocalLlm::load("no/such/model.gguf".as_ref(), LoadOptions::default()).unwrap_err();
    assert!(matches!(error, LlmError::ModelMissing { .. }));
    assert!(error.to_string().contains("run.sh"), "{error}");
}
