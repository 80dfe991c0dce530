//! DROM's embedded LLM: a GGUF model run in-process by llama.cpp (`llama-cpp-2`), with
//! grammar-constrained sampling.
//!
//! llama.cpp's context is not `Send`, so one worker thread owns the model and its
//! context; [`LocalLlm`] is a `Send + Sync` handle that queues requests to it. The worker
//! keeps the KV cache of the last prompt: a request that shares a prefix with the
//! previous one (the planner's long system prompt) only evaluates what is new.
//!
//! ```no_run
//! use drom_llm::{LocalLlm, Request};
//!
//! let llm = LocalLlm::load("SmolLM2-135M-Instruct.Q4_1.gguf".as_ref(), Default::default())?;
//! let reply = llm.generate(Request {
//!     messages: vec![("user".into(), "Say yes or no.".into())],
//!     grammar: Some(r#"root ::= "yes" | "no""#.into()),
//!     ..Request::default()
//! })?;
//! assert!(reply.text == "yes" || reply.text == "no");
//! # Ok::<(), drom_llm::LlmError>(())
//! ```
#![deny(missing_docs)]

use std::num::NonZeroU32;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock, mpsc};
use std::time::{Duration, Instant};

use llama_cpp_2::context::LlamaContext;
use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::llama_backend::LlamaBackend;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::model::{LlamaChatMessage, LlamaChatTemplate, LlamaModel};
use llama_cpp_2::sampling::LlamaSampler;
use llama_cpp_2::token::LlamaToken;

/// What can go wrong with the embedded model.
#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    /// The model file is not there.
    #[error("no model file at {}: {hint}", .path.display())]
    ModelMissing {
        /// Where it was looked for.
        path: PathBuf,
        /// How to install it.
        hint: String,
    },
    /// llama.cpp could not load the file.
    #[error("cannot load the model {}: {reason}", .path.display())]
    Load {
        /// The file.
        path: PathBuf,
        /// What llama.cpp said.
        reason: String,
    },
    /// The grammar did not compile.
    #[error("the grammar was refused by llama.cpp: {0}")]
    Grammar(String),
    /// The prompt does not fit the context window.
    #[error("the prompt has {tokens} tokens, the context holds {n_ctx}")]
    ContextFull {
        /// Prompt tokens.
        tokens: usize,
        /// Context size.
        n_ctx: u32,
    },
    /// Evaluation failed.
    #[error("llama.cpp failed: {0}")]
    Inference(String),
    /// The worker thread is gone (it panicked).
    #[error("the LLM worker thread stopped")]
    WorkerGone,
}

/// How the model is run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoadOptions {
    /// Context window, tokens.
    pub n_ctx: u32,
    /// CPU threads (0: every core).
    pub threads: usize,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            n_ctx: 4096,
            threads: 0,
        }
    }
}

/// One generation request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Chat messages `(role, content)`, formatted with the model's own chat template.
    pub messages: Vec<(String, String)>,
    /// A GBNF grammar the output must follow (root rule `root`).
    pub grammar: Option<String>,
    /// Most tokens to generate.
    pub max_tokens: usize,
    /// `None`: greedy (deterministic). `Some((temperature, seed))`: sampled, seeded.
    pub sampling: Option<(f32, u32)>,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            messages: Vec::new(),
            grammar: None,
            max_tokens: 256,
            sampling: None,
        }
    }
}

/// What the model produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Generation {
    /// The generated text.
    pub text: String,
    /// Tokens in the formatted prompt.
    pub prompt_tokens: usize,
    /// Of those, how many were reused from the previous request's cache.
    pub cached_tokens: usize,
    /// Tokens generated.
    pub generated_tokens: usize,
    /// Whether generation stopped at `max_tokens` rather than at the end of the output.
    pub truncated: bool,
    /// Wall time of the request.
    pub elapsed: Duration,
}

/// Facts about the loaded model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelInfo {
    /// The GGUF file.
    pub path: PathBuf,
    /// `general.name` from the file, or the file name.
    pub name: String,
    /// Parameters.
    pub n_params: u64,
    /// The context window in use.
    pub n_ctx: u32,
}

type Reply = mpsc::Sender<Result<Generation, LlmError>>;

/// A handle on the worker thread that owns the model.
pub struct LocalLlm {
    jobs: Mutex<mpsc::Sender<(Request, Reply)>>,
    info: ModelInfo,
}

impl std::fmt::Debug for LocalLlm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalLlm")
            .field("info", &self.info)
            .finish()
    }
}

static BACKEND: OnceLock<Result<LlamaBackend, String>> = OnceLock::new();

fn backend() -> Result<&'static LlamaBackend, LlmError> {
    let backend = BACKEND.get_or_init(|| {
        llama_cpp_2::send_logs_to_tracing(
            llama_cpp_2::LogOptions::default().with_logs_enabled(false),
        );
        LlamaBackend::init().map_err(|e| e.to_string())
    });
    backend.as_ref().map_err(|e| LlmError::Inference(e.clone()))
}

impl LocalLlm {
    /// Loads a GGUF file and starts its worker thread.
    pub fn load(path: &Path, options: LoadOptions) -> Result<LocalLlm, LlmError> {
        if !path.is_file() {
            return Err(LlmError::ModelMissing {
                path: path.to_path_buf(),
                hint: "run `./run.sh demo` or `./run.sh test` once to install the bundled model, or point DROM_LLM_MODEL at a GGUF file".to_string(),
            });
        }
        let (jobs, queue) = mpsc::channel::<(Request, Reply)>();
        let (ready, started) = mpsc::channel::<Result<ModelInfo, LlmError>>();
        let path = path.to_path_buf();
        std::thread::Builder::new()
            .name("drom-llm".to_string())
            .spawn(move || worker(path, options, ready, queue))
            .map_err(|e| LlmError::Inference(format!("cannot start the LLM thread: {e}")))?;
        let info = started.recv().map_err(|_| LlmError::WorkerGone)??;
        Ok(LocalLlm {
            jobs: Mutex::new(jobs),
            info,
        })
    }

    /// The loaded model.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// Generates a reply; requests from several threads are served one at a time.
    pub fn generate(&self, request: Request) -> Result<Generation, LlmError> {
        let (reply, answer) = mpsc::channel();
        self.jobs
            .lock()
            .map_err(|_| LlmError::WorkerGone)?
            .send((request, reply))
            .map_err(|_| LlmError::WorkerGone)?;
        answer.recv().map_err(|_| LlmError::WorkerGone)?
    }
}

fn worker(
    path: PathBuf,
    options: LoadOptions,
    ready: mpsc::Sender<Result<ModelInfo, LlmError>>,
    queue: mpsc::Receiver<(Request, Reply)>,
) {
    let loaded = (|| {
        let backend = backend()?;
        let model = LlamaModel::load_from_file(backend, &path, &LlamaModelParams::default())
            .map_err(|e| LlmError::Load {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        Ok::<_, LlmError>((backend, model))
    })();
    let (backend, model) = match loaded {
        Ok(loaded) => loaded,
        Err(error) => {
            let _ = ready.send(Err(error));
            return;
        }
    };
    let threads = if options.threads == 0 {
        std::thread::available_parallelism().map_or(2, |n| n.get())
    } else {
        options.threads
    };
    let threads = i32::try_from(threads).unwrap_or(2);
    let params = LlamaContextParams::default()
        .with_n_ctx(NonZeroU32::new(options.n_ctx))
        .with_n_batch(512)
        .with_n_threads(threads)
        .with_n_threads_batch(threads);
    let mut context = match model.new_context(backend, params) {
        Ok(context) => context,
        Err(e) => {
            let _ = ready.send(Err(LlmError::Load {
                path: path.clone(),
                reason: e.to_string(),
            }));
            return;
        }
    };
    let name = model
        .meta_val_str("general.name")
        .ok()
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
    let info = ModelInfo {
        path: path.clone(),
        name,
        n_params: model.n_params(),
        n_ctx: context.n_ctx(),
    };
    if ready.send(Ok(info)).is_err() {
        return;
    }
    let mut cache: Vec<LlamaToken> = Vec::new();
    while let Ok((request, reply)) = queue.recv() {
        let result = generate(&model, &mut context, &mut cache, &request);
        if result.is_err() {
            // A failed decode leaves the cache in an unknown state.
            context.clear_kv_cache();
            cache.clear();
        }
        let _ = reply.send(result);
    }
}

fn generate(
    model: &LlamaModel,
    context: &mut LlamaContext<'_>,
    cache: &mut Vec<LlamaToken>,
    request: &Request,
) -> Result<Generation, LlmError> {
    let started = Instant::now();
    let prompt = format_prompt(model, &request.messages)?;
    let vocab = model.vocab();
    let tokens = vocab.tokenize(prompt.as_bytes(), true, true);
    let n_ctx = context.n_ctx();
    if tokens.len() + request.max_tokens > n_ctx as usize {
        return Err(LlmError::ContextFull {
            tokens: tokens.len() + request.max_tokens,
            n_ctx,
        });
    }
    // Reuse the cached prefix; at least the last prompt token is evaluated for its logits.
    let mut reused = cache
        .iter()
        .zip(&tokens)
        .take_while(|(a, b)| a == b)
        .count();
    reused = reused.min(tokens.len().saturating_sub(1));
    context
        .kv_cache_seq_rm(0, Some(reused as u32), None)
        .map_err(|e| LlmError::Inference(e.to_string()))?;
    cache.truncate(reused);

    let mut batch = LlamaBatch::new(512, 1);
    let fresh = &tokens[reused..];
    for (chunk_index, chunk) in fresh.chunks(512).enumerate() {
        batch.clear();
        let last_chunk = (chunk_index + 1) * 512 >= fresh.len();
        for (offset, token) in chunk.iter().enumerate() {
            let position = reused + chunk_index * 512 + offset;
            let wants_logits = last_chunk && offset + 1 == chunk.len();
            batch
                .add(*token, position as i32, &[0], wants_logits)
                .map_err(|e| LlmError::Inference(e.to_string()))?;
        }
        context
            .decode(&mut batch)
            .map_err(|e| LlmError::Inference(e.to_string()))?;
        cache.extend_from_slice(chunk);
    }

    let mut samplers = Vec::new();
    if let Some(grammar) = &request.grammar {
        samplers.push(
            LlamaSampler::grammar(model, grammar, "root")
                .map_err(|e| LlmError::Grammar(e.to_string()))?,
        );
    }
    match request.sampling {
        None => samplers.push(LlamaSampler::greedy()),
        Some((temperature, seed)) => {
            samplers.push(LlamaSampler::temp(temperature));
            samplers.push(LlamaSampler::dist(seed));
        }
    }
    let mut sampler = LlamaSampler::chain_simple(samplers);

    let mut bytes = Vec::new();
    let mut generated = 0;
    let mut truncated = true;
    while generated < request.max_tokens {
        let token = sampler.sample(context, -1);
        if vocab.is_eog(token) {
            truncated = false;
            break;
        }
        vocab.token_to_piece_into(token, &mut bytes, false, None);
        generated += 1;
        batch.clear();
        batch
            .add(token, cache.len() as i32, &[0], true)
            .map_err(|e| LlmError::Inference(e.to_string()))?;
        context
            .decode(&mut batch)
            .map_err(|e| LlmError::Inference(e.to_string()))?;
        cache.push(token);
    }
    Ok(Generation {
        text: String::from_utf8_lossy(&bytes).into_owned(),
        prompt_tokens: tokens.len(),
        cached_tokens: reused,
        generated_tokens: generated,
        truncated,
        elapsed: started.elapsed(),
    })
}

fn format_prompt(model: &LlamaModel, messages: &[(String, String)]) -> Result<String, LlmError> {
    // Some GGUF files carry no template; llama.cpp knows the common ones by name.
    let template = match model.chat_template(None) {
        Ok(template) => template,
        Err(_) => {
            let architecture = model
                .meta_val_str("general.architecture")
                .unwrap_or_default();
            let name = if architecture.starts_with("gemma") {
                "gemma"
            } else {
                "chatml"
            };
            LlamaChatTemplate::new(name).map_err(|e| LlmError::Inference(e.to_string()))?
        }
    };
    let chat = messages
        .iter()
        .map(|(role, content)| LlamaChatMessage::new(role.clone(), content.clone()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| LlmError::Inference(e.to_string()))?;
    model
        .apply_chat_template(&template, &chat, true)
        .map_err(|e| LlmError::Inference(format!("cannot apply the chat template: {e}")))
}
