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
    /// A token would cross a network in plain text.
    #[error(
        "{url}: refusing to send the API key over plain http to another machine; use https, or pass --llm-insecure"
    )]
    Insecure {
        /// The endpoint, without userinfo.
        url: String,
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

impl BackendError {
    /// Whether the backend can answer no more requests (the embedded model's worker
    /// thread died): loading it again is the way on.
    pub fn is_gone(&self) -> bool {
        #[cfg(feature = "embedded")]
        if let BackendError::Local(drom_llm::LlmError::WorkerGone) = self {
            return true;
        }
        false
    }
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

/// A bearer token. Never printed: its `Debug` says only that there is one, and no error
/// or plan header carries it.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// Wraps a token.
    pub fn new(token: impl Into<String>) -> ApiKey {
        ApiKey(token.into())
    }

    /// The token, for the `Authorization` header.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

/// The host OpenAI's own keys are for.
const OPENAI_HOST: &str = "api.openai.com";

/// `(scheme, host)` of a URL such as `https://user:pw@host:8080/v1`, lower case.
fn scheme_and_host(url: &str) -> (String, String) {
    let (scheme, rest) = url.split_once("://").unwrap_or(("", url));
    let authority = rest.split(['/', '?', '#']).next().unwrap_or_default();
    let host_port = authority.rsplit_once('@').map_or(authority, |(_, h)| h);
    let host = match host_port.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or_default(),
        None => host_port.split(':').next().unwrap_or_default(),
    };
    (scheme.to_ascii_lowercase(), host.to_ascii_lowercase())
}

/// `url` without the `user:password@` part, for headers, reports and errors.
pub fn without_userinfo(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_string();
    };
    let end = rest.find(['/', '?', '#']).unwrap_or(rest.len());
    let (authority, path) = rest.split_at(end);
    let host = authority.rsplit_once('@').map_or(authority, |(_, h)| h);
    format!("{scheme}://{host}{path}")
}

/// The token for a server at `base_url`, read through `var` (the environment):
/// `DROM_LLM_API_KEY`, or `OPENAI_API_KEY` only when the server is OpenAI's own — an
/// OpenAI key is never sent to another host.
pub fn api_key_for(base_url: &str, var: impl Fn(&str) -> Option<String>) -> Option<ApiKey> {
    if let Some(key) = var("DROM_LLM_API_KEY").filter(|k| !k.is_empty()) {
        return Some(ApiKey(key));
    }
    let (_, host) = scheme_and_host(base_url);
    (host == OPENAI_HOST)
        .then(|| var("OPENAI_API_KEY"))
        .flatten()
        .filter(|k| !k.is_empty())
        .map(ApiKey)
}

/// Whether a token may go to `base_url`: over https, or to this machine (loopback,
/// where nothing crosses a network), or over plain http when `insecure` says so.
pub fn check_transport(base_url: &str, insecure: bool) -> Result<(), BackendError> {
    let (scheme, host) = scheme_and_host(base_url);
    let loopback = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    match scheme.as_str() {
        "https" => Ok(()),
        "http" if loopback || insecure => Ok(()),
        "http" => Err(BackendError::Insecure {
            url: without_userinfo(base_url),
        }),
        _ => Err(BackendError::Http {
            url: without_userinfo(base_url),
            reason: "not an http:// or https:// URL".to_string(),
        }),
    }
}

/// Longest reply accepted from a server, bytes (the grammar's answers are far shorter).
pub const MAX_REPLY_BYTES: usize = 64 * 1024;
/// Longest `Retry-After` waited for, seconds.
pub const MAX_RETRY_AFTER_S: u64 = 30;

/// An OpenAI-compatible chat-completions server (vLLM, Ollama, llama.cpp's server,
/// hosted APIs), asked for a JSON-schema response.
#[derive(Debug, Clone)]
pub struct OpenAiHttp {
    /// e.g. `http://127.0.0.1:8080/v1`.
    pub base_url: String,
    /// The model name the server knows.
    pub model: String,
    /// Bearer token, if the server wants one ([`api_key_for`]).
    pub api_key: Option<ApiKey>,
    /// Per-request timeout.
    pub timeout: Duration,
    /// Extra tries after a transport error or a 5xx/429 answer.
    pub retries: usize,
    /// Send the token over plain http to another machine ([`check_transport`]).
    pub insecure: bool,
}

impl OpenAiHttp {
    /// From `DROM_LLM_URL`, `DROM_LLM_MODEL_NAME` and the token [`api_key_for`] finds.
    pub fn from_env() -> Option<OpenAiHttp> {
        let base_url = std::env::var("DROM_LLM_URL").ok()?;
        Some(OpenAiHttp {
            api_key: api_key_for(&base_url, |name| std::env::var(name).ok()),
            base_url,
            model: std::env::var("DROM_LLM_MODEL_NAME").unwrap_or_else(|_| "default".to_string()),
            timeout: Duration::from_secs(60),
            retries: 2,
            insecure: false,
        })
    }

    /// The endpoint as given, userinfo included (the server may want it).
    fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }

    /// The endpoint as errors and reports name it: without userinfo.
    fn url(&self) -> String {
        without_userinfo(&self.endpoint())
    }
}

impl Backend for OpenAiHttp {
    fn describe(&self) -> String {
        format!(
            "OpenAI-compatible HTTP: {} at {}",
            self.model,
            without_userinfo(&self.base_url)
        )
    }

    fn complete(
        &self,
        messages: &[(String, String)],
        constraint: &Constraint,
        sampling: Option<(f32, u32)>,
    ) -> Result<Completion, BackendError> {
        let url = self.url();
        if self.api_key.is_some() {
            check_transport(&self.base_url, self.insecure)?;
        }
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
        let mut retry_after: Option<Duration> = None;
        for attempt in 0..=self.retries {
            if attempt > 0 {
                let backoff = Duration::from_millis(250 * (1 << attempt.min(4)));
                std::thread::sleep(retry_after.take().unwrap_or(backoff));
            }
            let endpoint = self.endpoint();
            let mut request = agent
                .post(&endpoint)
                .header("Content-Type", "application/json");
            if let Some(key) = &self.api_key {
                request = request.header("Authorization", &format!("Bearer {}", key.expose()));
            }
            let mut response = match request.send(body.to_string()) {
                Ok(response) => response,
                Err(error) => {
                    last_error = error.to_string();
                    continue;
                }
            };
            let status = response.status().as_u16();
            retry_after = response
                .headers()
                .get("retry-after")
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.trim().parse::<u64>().ok())
                .map(|s| Duration::from_secs(s.min(MAX_RETRY_AFTER_S)));
            let text = response
                .body_mut()
                .with_config()
                .limit(MAX_REPLY_BYTES as u64)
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
