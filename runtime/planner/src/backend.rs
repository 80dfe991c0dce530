//! LLM backends behind one trait: the embedded llama.cpp model and any
//! OpenAI-compatible HTTP server.

use std::path::Path;
use std::time::{Duration, Instant};

#[cfg(feature = "embedded")]
use drom_llm::{LoadOptions, LocalLlm, Request};
use serde_json::{Value, json};

use crate::grammar::Constraint;

/// One reply of a backend.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    /// The text (JSON when the constraint held).
    pub text: String,
    /// Wall time.
    pub latency: Duration,
    /// Whether the reply was cut at the token limit.
    pub truncated: bool,
}

/// Why a backend gave no reply.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The embedded model failed.
    #[cfg(feature = "embedded")]
    #[error(transparent)]
    Local(#[from] drom_llm::LlmError),
    /// This build has no embedded model (the `embedded` feature is off).
    #[cfg(not(feature = "embedded"))]
    #[error(
        "{}: this build plans over HTTP only (built without the `embedded` feature); pass --llm-url or rebuild with it",
        .0.display()
    )]
    NotBuilt(std::path::PathBuf),
    /// The HTTP server could not be reached or answered with an error.
    #[error("{url}: {reason}")]
    Http {
        /// The endpoint.
        url: String,
        /// What went wrong, after retries.
        reason: String,
    },
    /// The server answered, but not in the OpenAI chat-completions shape.
    #[error("{url}: unexpected reply: {reason}")]
    Protocol {
        /// The endpoint.
        url: String,
        /// What was missing.
        reason: String,
    },
}

/// A language model that answers chat messages under a constraint.
pub trait Backend: Send + Sync {
    /// `embedded llama.cpp: SmolLM2 135M Instruct`, for script headers and reports.
    fn describe(&self) -> String;
    /// One completion of `messages` whose output follows `constraint`; greedy when
    /// `sampling` is `None`, else at that `(temperature, seed)`.
    fn complete(
        &self,
        messages: &[(String, String)],
        constraint: &Constraint,
        sampling: Option<(f32, u32)>,
    ) -> Result<Completion, BackendError>;
}

/// The embedded default: a GGUF model in-process, grammar-constrained.
#[cfg(feature = "embedded")]
#[derive(Debug)]
pub struct Embedded {
    llm: LocalLlm,
    /// Most tokens per answer.
    pub max_tokens: usize,
}

#[cfg(feature = "embedded")]
impl Embedded {
    /// Loads the GGUF file.
    pub fn load(path: &Path) -> Result<Embedded, BackendError> {
        Ok(Embedded {
            llm: LocalLlm::load(path, LoadOptions::default())?,
            max_tokens: 1024,
        })
    }
}

/// Without the `embedded` feature there is no in-process model: loading one says so.
#[cfg(not(feature = "embedded"))]
#[derive(Debug)]
pub struct Embedded {
    /// Most tokens per answer.
    pub max_tokens: usize,
}

#[cfg(not(feature = "embedded"))]
impl Embedded {
    /// Fails: this build has no llama.cpp.
    pub fn load(path: &Path) -> Result<Embedded, BackendError> {
        Err(BackendError::NotBuilt(path.to_path_buf()))
    }
}

#[cfg(not(feature = "embedded"))]
impl Backend for Embedded {
    fn describe(&self) -> String {
        "embedded llama.cpp (not built)".to_string()
    }

    fn complete(
        &self,
        _messages: &[(String, String)],
        _constraint: &Constraint,
        _sampling: Option<(f32, u32)>,
    ) -> Result<Completion, BackendError> {
        Err(BackendError::NotBuilt(std::path::PathBuf::new()))
    }
}

#[cfg(feature = "embedded")]
impl Backend for Embedded {
    fn describe(&self) -> String {
        let info = self.llm.info();
        let file = info
            .path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        format!("embedded llama.cpp: {} ({file})", info.name)
    }

    fn complete(
        &self,
        messages: &[(String, String)],
        constraint: &Constraint,
        sampling: Option<(f32, u32)>,
    ) -> Result<Completion, BackendError> {
        let generation = self.llm.generate(Request {
            messages: messages.to_vec(),
            grammar: Some(constraint.gbnf.clone()),
            max_tokens: self.max_tokens,
            sampling,
        })?;
        Ok(Completion {
            text: generation.text,
            latency: generation.elapsed,
            truncated: generation.truncated,
        })
    }
}

/// An OpenAI-compatible chat-completions server (vLLM, Ollama, llama.cpp's server,
/// hosted APIs), asked for a JSON-schema response.
#[derive(Debug, Clone)]
pub struct OpenAiHttp {
    /// e.g. `http://127.0.0.1:8080/v1`.
    pub base_url: String,
    /// The model name the server knows.
    pub model: String,
    /// Bearer token, if the server wants one.
    pub api_key: Option<String>,
    /// Per-request timeout.
    pub timeout: Duration,
    /// Extra tries after a transport error or a 5xx/429 answer.
    pub retries: usize,
}

impl OpenAiHttp {
    /// From `DROM_LLM_URL`, `DROM_LLM_MODEL_NAME`, `DROM_LLM_API_KEY` (or `OPENAI_API_KEY`).
    pub fn from_env() -> Option<OpenAiHttp> {
        let base_url = std::env::var("DROM_LLM_URL").ok()?;
        Some(OpenAiHttp {
            base_url,
            model: std::env::var("DROM_LLM_MODEL_NAME").unwrap_or_else(|_| "default".to_string()),
            api_key: std::env::var("DROM_LLM_API_KEY")
                .or_else(|_| std::env::var("OPENAI_API_KEY"))
                .ok(),
            timeout: Duration::from_secs(60),
            retries: 2,
        })
    }

    fn url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

impl Backend for OpenAiHttp {
    fn describe(&self) -> String {
        format!(
            "OpenAI-compatible HTTP: {} at {}",
            self.model, self.base_url
        )
    }

    fn complete(
        &self,
        messages: &[(String, String)],
        constraint: &Constraint,
        sampling: Option<(f32, u32)>,
    ) -> Result<Completion, BackendError> {
        let url = self.url();
        let (temperature, seed) = sampling.unwrap_or((0.0, 0));
        let body = json!({
            "model": self.model,
            "temperature": temperature,
            "seed": seed,
            "messages": messages
                .iter()
                .map(|(role, content)| json!({"role": role, "content": content}))
                .collect::<Vec<_>>(),
            "response_format": {
                "type": "json_schema",
                "json_schema": {"name": "drom_plan", "strict": true, "schema": constraint.json_schema}
            }
        });
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(self.timeout))
            .http_status_as_error(false)
            .build()
            .into();
        let started = Instant::now();
        let mut last_error = String::new();
        for attempt in 0..=self.retries {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(250 * (1 << attempt.min(4))));
            }
            let mut request = agent.post(&url).header("Content-Type", "application/json");
            if let Some(key) = &self.api_key {
                request = request.header("Authorization", &format!("Bearer {key}"));
            }
            let mut response = match request.send(body.to_string()) {
                Ok(response) => response,
                Err(error) => {
                    last_error = error.to_string();
                    continue;
                }
            };
            let status = response.status().as_u16();
            let text = response
                .body_mut()
                .read_to_string()
                .unwrap_or_else(|e| format!("(unreadable body: {e})"));
            if status == 429 || status >= 500 {
                last_error = format!("HTTP {status}: {}", truncate(&text));
                continue;
            }
            if status != 200 {
                return Err(BackendError::Http {
                    url,
                    reason: format!("HTTP {status}: {}", truncate(&text)),
                });
            }
            let reply: Value = serde_json::from_str(&text).map_err(|e| BackendError::Protocol {
                url: url.clone(),
                reason: format!("not JSON ({e})"),
            })?;
            let choice = &reply["choices"][0];
            let content =
                choice["message"]["content"]
                    .as_str()
                    .ok_or_else(|| BackendError::Protocol {
                        url: url.clone(),
                        reason: "no choices[0].message.content".to_string(),
                    })?;
            return Ok(Completion {
                text: content.to_string(),
                latency: started.elapsed(),
                truncated: choice["finish_reason"] == "length",
            });
        }
        Err(BackendError::Http {
            url,
            reason: format!("{} tries failed; last: {last_error}", self.retries + 1),
        })
    }
}

fn truncate(text: &str) -> String {
    text.chars().take(200).collect()
}
