//! A blocking client for OpenAI-compatible chat-completions servers (OpenAI, vLLM,
//! llama.cpp, Ollama, LM Studio, …): `POST {base_url}/chat/completions`.
//!
//! One [`ChatClient`] per conversation partner: it owns the HTTP connection pool, retries
//! what is worth retrying (429, 500, 502, 503, 504, timeouts, transport errors) with capped
//! exponential backoff that honours `Retry-After`, and counts every HTTP request it sends
//! against an optional life-long budget ([`ChatConfig::max_requests`]).
//!
//! The API key is only ever put into the `Authorization` header (marked sensitive). It is
//! never printed by `Debug`, and every piece of server or transport text that goes into a
//! [`ChatError`] has the key removed first, so an error can be logged or shown as it is.
//!
//! Images travel as `data:image/png;base64,…` URLs; [`Message::to_record_json`] is the form
//! for records, with each image replaced by its length and [`digest_bytes`].

use std::fmt;
use std::time::{Duration, Instant};

use base64::Engine as _;
use serde_json::{Map, Value, json};

use crate::net::{backoff, error_chain, is_timeout_io, parse_retry_after, read_bounded};

/// The most bytes of a successful response body that are read; a bigger body is
/// [`ChatError::Malformed`].
pub const MAX_BODY_BYTES: u64 = 8 * 1024 * 1024;

/// The most bytes of an error response body that are read (only an excerpt is kept).
const MAX_ERROR_BODY_BYTES: u64 = 64 * 1024;

/// The most characters of server text kept in an error message.
const MAX_EXCERPT_CHARS: usize = 400;

/// What replaces the API key wherever it would appear in text.
const REDACTED: &str = "[redacted]";

/// How to reach a chat-completions server and how patient to be with it.
#[derive(Clone)]
pub struct ChatConfig {
    /// The API root, e.g. `http://127.0.0.1:8080/v1`; requests go to
    /// `{base_url}/chat/completions` (a trailing `/` is ignored). Must be `http://` or
    /// `https://`, without user name or password.
    pub base_url: String,
    /// The model name sent with every request.
    pub model: String,
    /// Sent as `Authorization: Bearer KEY` when set. Never printed.
    pub api_key: Option<String>,
    /// The limit of one HTTP request, connecting and reading the whole answer included.
    pub timeout: Duration,
    /// Retries after a 429, 500, 502, 503, 504, a timeout or a transport error (so at most
    /// `max_retries + 1` requests per [`ChatClient::complete`]).
    pub max_retries: u32,
    /// The first retry waits this long, each further one twice as long as the one before.
    pub backoff: Duration,
    /// The cap on any single wait, a server's `Retry-After` included.
    pub max_backoff: Duration,
    /// The most HTTP requests the client may send over its whole life (`None`: no limit).
    pub max_requests: Option<u32>,
    /// The sampling temperature (`None`: the server's default; not sent).
    pub temperature: Option<f64>,
    /// The most tokens of the answer, sent as `max_tokens` (`None`: not sent).
    pub max_tokens: Option<u32>,
}

impl ChatConfig {
    /// A configuration with the defaults: no key, a 120 s timeout, 3 retries, 500 ms backoff
    /// capped at 30 s, no request budget, and the server's own temperature and length limit.
    pub fn new(base_url: impl Into<String>, model: impl Into<String>) -> ChatConfig {
        ChatConfig {
            base_url: base_url.into(),
            model: model.into(),
            api_key: None,
            timeout: Duration::from_secs(120),
            max_retries: 3,
            backoff: Duration::from_millis(500),
            max_backoff: Duration::from_secs(30),
            max_requests: None,
            temperature: None,
            max_tokens: None,
        }
    }

    /// The URL requests are sent to.
    pub fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

impl fmt::Debug for ChatConfig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ChatConfig")
            .field("base_url", &self.base_url)
            .field("model", &self.model)
            .field("api_key", &self.api_key.as_ref().map(|_| REDACTED))
            .field("timeout", &self.timeout)
            .field("max_retries", &self.max_retries)
            .field("backoff", &self.backoff)
            .field("max_backoff", &self.max_backoff)
            .field("max_requests", &self.max_requests)
            .field("temperature", &self.temperature)
            .field("max_tokens", &self.max_tokens)
            .finish()
    }
}

/// Who speaks a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Instructions (`"system"`).
    System,
    /// The user (`"user"`).
    User,
    /// The model (`"assistant"`), e.g. an earlier answer in a multi-turn exchange.
    Assistant,
}

impl Role {
    /// The role's name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::System => "system",
            Role::User => "user",
            Role::Assistant => "assistant",
        }
    }
}

/// One piece of a message's content.
#[derive(Clone, PartialEq, Eq)]
pub enum Part {
    /// Text.
    Text(String),
    /// A PNG image, its file bytes (sent base64-encoded in a `data:` URL).
    ImagePng(Vec<u8>),
}

impl fmt::Debug for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Part::Text(text) => f.debug_tuple("Text").field(text).finish(),
            Part::ImagePng(bytes) => write!(
                f,
                "ImagePng({} bytes, fnv1a64 {})",
                bytes.len(),
                digest_bytes(bytes)
            ),
        }
    }
}

/// One message of a conversation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// Who speaks.
    pub role: Role,
    /// What is said, in order. A single [`Part::Text`] is sent as a plain string content,
    /// anything else as an array of content parts.
    pub parts: Vec<Part>,
}

impl Message {
    /// A message of one text part.
    pub fn text(role: Role, text: impl Into<String>) -> Message {
        Message {
            role,
            parts: vec![Part::Text(text.into())],
        }
    }

    /// A system message of one text part.
    pub fn system(text: impl Into<String>) -> Message {
        Message::text(Role::System, text)
    }

    /// A user message of one text part.
    pub fn user(text: impl Into<String>) -> Message {
        Message::text(Role::User, text)
    }

    /// An assistant message of one text part.
    pub fn assistant(text: impl Into<String>) -> Message {
        Message::text(Role::Assistant, text)
    }

    /// The message with a PNG image appended.
    pub fn with_image_png(mut self, png: Vec<u8>) -> Message {
        self.parts.push(Part::ImagePng(png));
        self
    }

    /// The message as the API wants it: `{"role", "content"}`, images as base64 `data:` URLs.
    pub fn to_api_json(&self) -> Value {
        self.to_json(|bytes| {
            let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
            json!({
                "type": "image_url",
                "image_url": { "url": format!("data:image/png;base64,{b64}") }
            })
        })
    }

    /// The message as JSON for records: the API form, except that each image is
    /// `{"type": "image", "png_fnv1a64": DIGEST, "bytes": N}` ([`digest_bytes`] of the PNG
    /// file and its length) instead of its base64 text.
    pub fn to_record_json(&self) -> Value {
        self.to_json(|bytes| {
            json!({
                "type": "image",
                "png_fnv1a64": digest_bytes(bytes),
                "bytes": bytes.len(),
            })
        })
    }

    fn to_json(&self, image: impl Fn(&[u8]) -> Value) -> Value {
        let content = match self.parts.as_slice() {
            [] => Value::String(String::new()),
            [Part::Text(text)] => Value::String(text.clone()),
            parts => Value::Array(
                parts
                    .iter()
                    .map(|part| match part {
                        Part::Text(text) => json!({ "type": "text", "text": text }),
                        Part::ImagePng(bytes) => image(bytes),
                    })
                    .collect(),
            ),
        };
        json!({ "role": self.role.as_str(), "content": content })
    }
}

/// The 64-bit FNV-1a digest of `bytes` as 16 hex digits: the same function as
/// [`crate::campaign::record::scene_digest`], for bytes that need not be UTF-8.
pub fn digest_bytes(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The shape asked of the answer.
#[derive(Debug, Clone, PartialEq)]
pub enum ResponseFormat {
    /// Free text (no `response_format` is sent).
    Text,
    /// JSON that a strict JSON Schema accepts, sent as
    /// `{"type": "json_schema", "json_schema": {"name", "strict": true, "schema"}}`.
    JsonSchema {
        /// The schema's name (letters, digits, `_` and `-` for OpenAI).
        name: String,
        /// The schema.
        schema: Value,
    },
}

impl ResponseFormat {
    /// The `response_format` value of the request body (`None` for [`ResponseFormat::Text`]).
    pub fn to_json(&self) -> Option<Value> {
        match self {
            ResponseFormat::Text => None,
            ResponseFormat::JsonSchema { name, schema } => Some(json!({
                "type": "json_schema",
                "json_schema": { "name": name, "strict": true, "schema": schema }
            })),
        }
    }
}

/// One chat completion to ask for.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatRequest {
    /// The conversation so far.
    pub messages: Vec<Message>,
    /// The shape of the answer.
    pub response_format: ResponseFormat,
}

impl ChatRequest {
    /// A request for free text.
    pub fn new(messages: Vec<Message>) -> ChatRequest {
        ChatRequest {
            messages,
            response_format: ResponseFormat::Text,
        }
    }

    /// The same request, asking for JSON that `schema` accepts.
    pub fn with_json_schema(mut self, name: impl Into<String>, schema: Value) -> ChatRequest {
        self.response_format = ResponseFormat::JsonSchema {
            name: name.into(),
            schema,
        };
        self
    }

    /// The request as JSON for records ([`Message::to_record_json`]; no image bytes).
    pub fn to_record_json(&self) -> Value {
        let mut record = Map::new();
        record.insert(
            "messages".into(),
            self.messages.iter().map(Message::to_record_json).collect(),
        );
        if let Some(format) = self.response_format.to_json() {
            record.insert("response_format".into(), format);
        }
        Value::Object(record)
    }
}

/// Tokens a completion used, as the server reported them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Usage {
    /// Tokens of the request.
    pub prompt_tokens: u64,
    /// Tokens of the answer.
    pub completion_tokens: u64,
}

/// A completion.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatAnswer {
    /// The answer's text (`choices[0].message.content`).
    pub content: String,
    /// Why the model stopped (`"stop"`, `"length"`, …), when the server says.
    pub finish_reason: Option<String>,
    /// Tokens used, when the server reports them.
    pub usage: Option<Usage>,
    /// HTTP requests this completion took, retries included.
    pub requests: u32,
    /// Wall time of the whole call, waits between retries included.
    pub elapsed: Duration,
}

impl ChatAnswer {
    /// Whether the model was cut off by the length limit (`finish_reason` `"length"`), so the
    /// content is probably incomplete.
    pub fn truncated(&self) -> bool {
        self.finish_reason.as_deref() == Some("length")
    }
}

/// Why a completion could not be had. No variant's text ever contains the API key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChatError {
    /// A request was not answered in time, on the last attempt.
    #[error("the model server did not answer within {after:?}")]
    Timeout {
        /// The per-request limit ([`ChatConfig::timeout`]).
        after: Duration,
    },
    /// The server answered with an HTTP error status that is not retried, or a retried one
    /// on the last attempt.
    #[error("the model server answered HTTP {status}: {message}")]
    Status {
        /// The HTTP status code.
        status: u16,
        /// The server's `error.message` when the body is JSON, else an excerpt of the body.
        message: String,
    },
    /// The request budget ([`ChatConfig::max_requests`]) is spent.
    #[error("the request budget of {max_requests} HTTP requests is spent")]
    BudgetSpent {
        /// The budget.
        max_requests: u32,
    },
    /// The server could not be reached or the connection broke, on the last attempt.
    #[error("cannot talk to the model server: {0}")]
    Transport(String),
    /// The server answered 200 but not with a chat completion.
    #[error("the model server's answer is not a chat completion: {0}")]
    Malformed(String),
    /// The model refused (`message.refusal` set, no content).
    #[error("the model refused: {0}")]
    Refusal(String),
    /// The configuration cannot work.
    #[error("bad model-server configuration: {0}")]
    BadConfig(String),
}

impl ChatError {
    /// Whether another attempt may succeed (429, 500, 502, 503, 504, timeouts, transport).
    pub fn is_retryable(&self) -> bool {
        match self {
            ChatError::Timeout { .. } | ChatError::Transport(_) => true,
            ChatError::Status { status, .. } => retryable_status(*status),
            _ => false,
        }
    }

    fn code_str(&self) -> &'static str {
        match self {
            ChatError::Timeout { .. } => "agent::timeout",
            ChatError::Status { .. } => "agent::status",
            ChatError::BudgetSpent { .. } => "agent::budget_spent",
            ChatError::Transport(_) => "agent::transport",
            ChatError::Malformed(_) => "agent::malformed",
            ChatError::Refusal(_) => "agent::refusal",
            ChatError::BadConfig(_) => "agent::bad_config",
        }
    }

    fn help_str(&self) -> &'static str {
        match self {
            ChatError::Timeout { .. } => {
                "the server may be overloaded or the model slow to load; raise the timeout, \
                 or check that the server is up"
            }
            ChatError::Status {
                status: 401 | 403, ..
            } => {
                "the server refused the credentials; check the API key (and that it is meant \
                 for this server)"
            }
            ChatError::Status { status: 404, .. } => {
                "check the base URL (it usually ends in /v1) and the model name"
            }
            ChatError::Status {
                status: 400 | 422, ..
            } => {
                "the server rejected the request; check the model name, and whether this \
                 server supports images and json_schema response formats"
            }
            ChatError::Status { status: 429, .. } => {
                "the server is rate limiting; wait, raise the retries or backoff, or lower \
                 the request rate"
            }
            ChatError::Status {
                status: 300..=399, ..
            } => {
                "the server redirected, which is not followed; set the base URL to the final \
                 address"
            }
            ChatError::Status {
                status: 500..=599, ..
            } => "the server failed; check its log, or try again later",
            ChatError::Status { .. } => "check the base URL, the model name and the API key",
            ChatError::BudgetSpent { .. } => {
                "raise the request budget (max_requests) if more requests are worth their cost"
            }
            ChatError::Transport(_) => {
                "check that the server is running and that the base URL (host, port, http vs \
                 https) is right"
            }
            ChatError::Malformed(_) => {
                "check that the base URL points at an OpenAI-compatible API (it usually ends \
                 in /v1)"
            }
            ChatError::Refusal(_) => "rephrase the request, or use another model",
            ChatError::BadConfig(_) => "fix the model-server settings and run again",
        }
    }
}

impl miette::Diagnostic for ChatError {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        Some(Box::new(self.code_str()))
    }

    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        Some(Box::new(self.help_str()))
    }
}

fn retryable_status(status: u16) -> bool {
    matches!(status, 429 | 500 | 502 | 503 | 504)
}

/// A chat-completions client: one HTTP connection pool, one request budget.
pub struct ChatClient {
    config: ChatConfig,
    endpoint: String,
    http: reqwest::blocking::Client,
    requests_made: u32,
}

impl fmt::Debug for ChatClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ChatClient")
            .field("config", &self.config)
            .field("requests_made", &self.requests_made)
            .finish_non_exhaustive()
    }
}

/// One attempt's failure, with the server's wish for the wait before the next one.
struct Failure {
    error: ChatError,
    retry_after: Option<Duration>,
}

impl From<ChatError> for Failure {
    fn from(error: ChatError) -> Failure {
        Failure {
            error,
            retry_after: None,
        }
    }
}

impl ChatClient {
    /// A client for `config`, after checking it: the base URL must be `http(s)://host…`
    /// without credentials, query or fragment; the model name non-empty; the timeout
    /// positive; the key a valid header value; the temperature finite and not negative.
    pub fn new(config: ChatConfig) -> Result<ChatClient, ChatError> {
        let base = config.base_url.trim_end_matches('/');
        let lower = base.to_ascii_lowercase();
        if !(lower.starts_with("http://") || lower.starts_with("https://")) {
            return Err(ChatError::BadConfig(format!(
                "the base URL {base:?} must start with http:// or https://"
            )));
        }
        let url = reqwest::Url::parse(base).map_err(|e| {
            ChatError::BadConfig(format!("the base URL {base:?} is not a valid URL: {e}"))
        })?;
        if url.host_str().is_none_or(str::is_empty) {
            return Err(ChatError::BadConfig(format!(
                "the base URL {base:?} has no host"
            )));
        }
        if !url.username().is_empty() || url.password().is_some() {
            return Err(ChatError::BadConfig(
                "the base URL must not contain a user name or password; put the key in the \
                 API key setting"
                    .into(),
            ));
        }
        if url.query().is_some() || url.fragment().is_some() {
            return Err(ChatError::BadConfig(format!(
                "the base URL {base:?} must not have a query or fragment"
            )));
        }
        if config.model.trim().is_empty() {
            return Err(ChatError::BadConfig("the model name is empty".into()));
        }
        if config.timeout.is_zero() {
            return Err(ChatError::BadConfig("the timeout must be positive".into()));
        }
        if let Some(t) = config.temperature
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(ChatError::BadConfig(format!(
                "the temperature must be a number ≥ 0, not {t}"
            )));
        }
        if config.max_tokens == Some(0) {
            return Err(ChatError::BadConfig("max_tokens must be at least 1".into()));
        }

        let mut headers = reqwest::header::HeaderMap::new();
        if let Some(key) = &config.api_key {
            if key.is_empty() {
                return Err(ChatError::BadConfig(
                    "the API key is empty; leave it unset instead".into(),
                ));
            }
            let mut value = reqwest::header::HeaderValue::from_str(&format!("Bearer {key}"))
                .map_err(|_| {
                    ChatError::BadConfig(
                        "the API key contains characters not allowed in an HTTP header \
                         (a line break or other control character?)"
                            .into(),
                    )
                })?;
            value.set_sensitive(true);
            headers.insert(reqwest::header::AUTHORIZATION, value);
        }

        let mut builder = reqwest::blocking::Client::builder()
            .user_agent(concat!("vlamotor/", env!("CARGO_PKG_VERSION")))
            .default_headers(headers)
            .timeout(config.timeout)
            .connect_timeout(config.timeout)
            .redirect(reqwest::redirect::Policy::none())
            .retry(reqwest::retry::never());
        // A model server on this machine is never behind the user's proxy.
        if matches!(
            url.host_str(),
            Some("localhost" | "127.0.0.1" | "[::1]" | "::1")
        ) {
            builder = builder.no_proxy();
        }
        let http = builder.build().map_err(|e| {
            ChatError::BadConfig(redact(
                &format!("cannot set up the HTTP client: {}", error_chain(&e)),
                config.api_key.as_deref(),
            ))
        })?;
        Ok(ChatClient {
            endpoint: config.endpoint(),
            config,
            http,
            requests_made: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ChatConfig {
        &self.config
    }

    /// HTTP requests sent over the client's life, retries included.
    pub fn requests_made(&self) -> u32 {
        self.requests_made
    }

    /// The JSON body sent for `request` (images base64-encoded: not for records; see
    /// [`ChatRequest::to_record_json`]).
    pub fn request_body(&self, request: &ChatRequest) -> Value {
        let mut body = Map::new();
        body.insert("model".into(), Value::String(self.config.model.clone()));
        body.insert(
            "messages".into(),
            request.messages.iter().map(Message::to_api_json).collect(),
        );
        if let Some(t) = self.config.temperature {
            body.insert("temperature".into(), json!(t));
        }
        if let Some(n) = self.config.max_tokens {
            body.insert("max_tokens".into(), json!(n));
        }
        if let Some(format) = request.response_format.to_json() {
            body.insert("response_format".into(), format);
        }
        Value::Object(body)
    }

    /// Ask for one completion.
    ///
    /// A 429, 500, 502, 503 or 504, a timeout or a transport error is retried up to
    /// [`ChatConfig::max_retries`] times, waiting `min(max_backoff, Retry-After)` when the
    /// server sends a numeric `Retry-After`, else `min(max_backoff, backoff · 2^k)` before
    /// retry k (from 0). Other statuses, malformed answers and refusals return at once.
    ///
    /// Every HTTP request counts against [`ChatConfig::max_requests`]. When the budget is
    /// spent before a request — the first or a retry — the call returns
    /// [`ChatError::BudgetSpent`] without sending it (so a call that ran out of budget while
    /// retrying reports `BudgetSpent`, not the error it was retrying; that error is only
    /// returned when the retries, not the budget, run out).
    pub fn complete(&mut self, request: &ChatRequest) -> Result<ChatAnswer, ChatError> {
        let start = Instant::now();
        let body = serde_json::to_vec(&self.request_body(request))
            .map_err(|e| ChatError::BadConfig(format!("cannot encode the request: {e}")))?;
        let mut requests = 0u32;
        let mut attempt = 0u32;
        loop {
            if let Some(max_requests) = self.config.max_requests
                && self.requests_made >= max_requests
            {
                return Err(ChatError::BudgetSpent { max_requests });
            }
            self.requests_made = self.requests_made.saturating_add(1);
            requests += 1;
            let failure = match self.attempt(&body) {
                Ok(mut answer) => {
                    answer.requests = requests;
                    answer.elapsed = start.elapsed();
                    return Ok(answer);
                }
                Err(failure) => failure,
            };
            if !failure.error.is_retryable() || attempt >= self.config.max_retries {
                return Err(failure.error);
            }
            if let Some(max_requests) = self.config.max_requests
                && self.requests_made >= max_requests
            {
                return Err(ChatError::BudgetSpent { max_requests });
            }
            std::thread::sleep(self.wait(attempt, failure.retry_after));
            attempt += 1;
        }
    }

    /// The wait before retry `attempt` (from 0).
    fn wait(&self, attempt: u32, retry_after: Option<Duration>) -> Duration {
        backoff(
            self.config.backoff,
            attempt,
            self.config.max_backoff,
            retry_after,
        )
    }

    /// One HTTP request and its answer.
    fn attempt(&self, body: &[u8]) -> Result<ChatAnswer, Failure> {
        let key = self.config.api_key.as_deref();
        let response = self
            .http
            .post(&self.endpoint)
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .header(reqwest::header::ACCEPT, "application/json")
            .body(body.to_vec())
            .send()
            .map_err(|e| self.request_error(&e))?;
        let status = response.status().as_u16();
        if !(200..300).contains(&status) {
            let retry_after = response
                .headers()
                .get(reqwest::header::RETRY_AFTER)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| parse_retry_after(v, self.config.max_backoff));
            let location = response
                .headers()
                .get(reqwest::header::LOCATION)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string);
            // An unreadable error body still leaves the status to report.
            let text = read_bounded(response, MAX_ERROR_BODY_BYTES)
                .map(|(bytes, _)| String::from_utf8_lossy(&bytes).into_owned())
                .unwrap_or_default();
            let mut message = error_message(&text, key);
            if let Some(location) = location {
                message = format!("{message} (redirect to {})", redact(&location, key));
            }
            return Err(Failure {
                error: ChatError::Status { status, message },
                retry_after,
            });
        }
        let (bytes, complete) = read_bounded(response, MAX_BODY_BYTES).map_err(|e| {
            if is_timeout_io(&e) {
                ChatError::Timeout {
                    after: self.config.timeout,
                }
            } else {
                ChatError::Transport(redact(
                    &format!("reading the answer failed: {}", error_chain(&e)),
                    key,
                ))
            }
        })?;
        if !complete {
            return Err(ChatError::Malformed(format!(
                "the answer is larger than {} MiB",
                MAX_BODY_BYTES / (1024 * 1024)
            ))
            .into());
        }
        parse_answer(&bytes, key).map_err(Failure::from)
    }

    fn request_error(&self, e: &reqwest::Error) -> Failure {
        let key = self.config.api_key.as_deref();
        let error = if e.is_timeout() {
            ChatError::Timeout {
                after: self.config.timeout,
            }
        } else if e.is_builder() {
            ChatError::BadConfig(redact(
                &format!("cannot build the request: {}", error_chain(e)),
                key,
            ))
        } else {
            ChatError::Transport(redact(&error_chain(e), key))
        };
        error.into()
    }
}

/// `text` with every occurrence of the key replaced.
fn redact(text: &str, key: Option<&str>) -> String {
    match key {
        Some(key) if !key.is_empty() => text.replace(key, REDACTED),
        _ => text.to_string(),
    }
}

/// At most [`MAX_EXCERPT_CHARS`] characters of `text`, trimmed, with `…` when cut.
fn excerpt(text: &str) -> String {
    let text = text.trim();
    match text.char_indices().nth(MAX_EXCERPT_CHARS) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

/// The server's error text: `error.message` (or `error` / `message` when a string) of a
/// JSON body, else an excerpt of the body; the key removed before anything is cut.
fn error_message(body: &str, key: Option<&str>) -> String {
    let body = redact(body, key);
    let from_json = serde_json::from_str::<Value>(&body).ok().and_then(|v| {
        v.pointer("/error/message")
            .or_else(|| v.get("error"))
            .or_else(|| v.get("message"))
            .or_else(|| v.get("detail"))
            .and_then(Value::as_str)
            .map(str::to_string)
    });
    let message = excerpt(from_json.as_deref().unwrap_or(&body));
    if message.is_empty() {
        "(no message)".into()
    } else {
        message
    }
}

/// The completion in a 200 body.
fn parse_answer(bytes: &[u8], key: Option<&str>) -> Result<ChatAnswer, ChatError> {
    // Server text is redacted before it is cut, so no prefix of the key survives a cut.
    let show = |text: &str| excerpt(&redact(text, key));
    let malformed = |what: String| ChatError::Malformed(redact(&what, key));
    let value: Value = serde_json::from_slice(bytes).map_err(|e| {
        malformed(format!(
            "not JSON ({e}): {}",
            show(&String::from_utf8_lossy(bytes))
        ))
    })?;
    let Some(choice) = value
        .get("choices")
        .and_then(Value::as_array)
        .and_then(|c| c.first())
    else {
        if let Some(message) = value.pointer("/error/message").and_then(Value::as_str) {
            return Err(malformed(format!(
                "no choices; the server says: {}",
                show(message)
            )));
        }
        return Err(malformed(format!(
            "no choices: {}",
            show(&value.to_string())
        )));
    };
    let Some(message) = choice.get("message") else {
        return Err(malformed("choices[0] has no message".into()));
    };
    let finish_reason = choice
        .get("finish_reason")
        .and_then(Value::as_str)
        .map(str::to_string);
    let content = match message.get("content") {
        Some(Value::String(text)) => text.clone(),
        None | Some(Value::Null) => {
            if let Some(refusal) = message.get("refusal").and_then(Value::as_str) {
                return Err(ChatError::Refusal(show(refusal)));
            }
            return Err(malformed(
                "choices[0].message.content is missing or null (a tool call?)".into(),
            ));
        }
        Some(other) => {
            return Err(malformed(format!(
                "choices[0].message.content is not a string: {}",
                show(&other.to_string())
            )));
        }
    };
    let usage = value.get("usage").and_then(|u| {
        Some(Usage {
            prompt_tokens: u.get("prompt_tokens")?.as_u64()?,
            completion_tokens: u.get("completion_tokens")?.as_u64()?,
        })
    });
    Ok(ChatAnswer {
        content,
        finish_reason,
        usage,
        requests: 0,
        elapsed: Duration::ZERO,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_byte_digest_is_the_scene_digest() {
        for text in ["", "a", "foobar", "{\"objects\": []}"] {
            assert_eq!(
                digest_bytes(text.as_bytes()),
                crate::campaign::record::scene_digest(text)
            );
        }
    }

    #[test]
    fn retry_after_is_a_capped_non_negative_number() {
        let cap = Duration::from_secs(30);
        assert_eq!(parse_retry_after("0", cap), Some(Duration::ZERO));
        assert_eq!(
            parse_retry_after(" 1.5 ", cap),
            Some(Duration::from_millis(1500))
        );
        assert_eq!(parse_retry_after("1e300", cap), Some(cap));
        assert_eq!(parse_retry_after("-1", cap), None);
        assert_eq!(parse_retry_after("NaN", cap), None);
        assert_eq!(parse_retry_after("inf", cap), None);
        assert_eq!(
            parse_retry_after("Wed, 21 Oct 2015 07:28:00 GMT", cap),
            None
        );
    }

    #[test]
    fn backoff_doubles_and_is_capped() {
        let mut config = ChatConfig::new("http://127.0.0.1:1/v1", "m");
        config.backoff = Duration::from_millis(100);
        config.max_backoff = Duration::from_millis(350);
        let Ok(client) = ChatClient::new(config) else {
            panic!("valid config")
        };
        assert_eq!(client.wait(0, None), Duration::from_millis(100));
        assert_eq!(client.wait(1, None), Duration::from_millis(200));
        assert_eq!(client.wait(2, None), Duration::from_millis(350));
        assert_eq!(client.wait(200, None), Duration::from_millis(350));
        assert_eq!(
            client.wait(0, Some(Duration::from_secs(9))),
            Duration::from_millis(350)
        );
    }

    #[test]
    fn error_text_is_redacted_before_it_is_cut() {
        let key = "sk-secret-key-1234567890";
        let body = format!("{}{key}", "x".repeat(MAX_EXCERPT_CHARS - 5));
        let message = error_message(&body, Some(key));
        assert!(!message.contains("sk-secret"), "{message}");
        let json = format!(r#"{{"error": {{"message": "bad key {key}"}}}}"#);
        assert_eq!(error_message(&json, Some(key)), "bad key [redacted]");
        assert_eq!(error_message("  ", Some(key)), "(no message)");
    }

    #[test]
    fn bad_configs_are_refused() {
        let bad = |edit: fn(&mut ChatConfig)| {
            let mut config = ChatConfig::new("http://127.0.0.1:8080/v1", "m");
            edit(&mut config);
            matches!(ChatClient::new(config), Err(ChatError::BadConfig(_)))
        };
        assert!(bad(|c| c.base_url = "ftp://host/v1".into()));
        assert!(bad(|c| c.base_url = "127.0.0.1:8080/v1".into()));
        assert!(bad(|c| c.base_url = "http://".into()));
        assert!(bad(|c| c.base_url = "http://user:pw@host/v1".into()));
        assert!(bad(|c| c.model = " ".into()));
        assert!(bad(|c| c.timeout = Duration::ZERO));
        assert!(bad(|c| c.temperature = Some(f64::NAN)));
        assert!(bad(|c| c.api_key = Some("line\nbreak".into())));
        assert!(bad(|c| c.api_key = Some(String::new())));
        assert!(!bad(|c| c.base_url = "HTTPS://api.example.com/v1/".into()));
    }

    #[test]
    fn the_endpoint_ignores_a_trailing_slash() {
        let config = ChatConfig::new("http://h:1/v1/", "m");
        assert_eq!(config.endpoint(), "http://h:1/v1/chat/completions");
    }

    #[test]
    fn a_refusal_and_odd_contents_are_told_apart() {
        let refusal =
            br#"{"choices":[{"message":{"content":null,"refusal":"no"},"finish_reason":"stop"}]}"#;
        assert_eq!(
            parse_answer(refusal, None),
            Err(ChatError::Refusal("no".into()))
        );
        let array = br#"{"choices":[{"message":{"content":[1]}}]}"#;
        assert!(matches!(
            parse_answer(array, None),
            Err(ChatError::Malformed(_))
        ));
        let empty = br#"{"choices":[]}"#;
        assert!(matches!(
            parse_answer(empty, None),
            Err(ChatError::Malformed(_))
        ));
        let ok = br#"{"choices":[{"message":{"content":"hi"}}]}"#;
        let Ok(answer) = parse_answer(ok, None) else {
            panic!("a completion")
        };
        assert_eq!(answer.content, "hi");
        assert_eq!(answer.usage, None);
        assert!(!answer.truncated());
    }
}
