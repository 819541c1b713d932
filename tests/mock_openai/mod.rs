//! A scripted OpenAI-compatible chat-completions server for tests: HTTP/1.1 on 127.0.0.1
//! with an ephemeral port, std only. It answers the requests in the order they arrive with
//! the scripted answers, then `500 script exhausted`, and records what it received.
//!
//! Every connection gets its own thread (so a delayed answer does not hold up a client's
//! retry) and one answer, with `Connection: close`. Dropping the [`MockServer`] stops the
//! listener and joins its thread; connection threads end on their own (reads time out
//! after a few seconds, delays stop early once the server is dropped).
//!
//! A scripted body may contain `{{authorization}}`, replaced by the `Authorization` header
//! the request carried (for tests that a client never shows a server's echo of its key).

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The most bytes of request head (request line and headers) read.
const MAX_HEAD_BYTES: usize = 64 * 1024;
/// The most bytes of request body read.
const MAX_BODY_BYTES: usize = 64 * 1024 * 1024;
/// A connection whose client says nothing for this long is dropped.
const READ_TIMEOUT: Duration = Duration::from_secs(5);

/// One scripted answer.
#[derive(Debug, Clone)]
pub struct Scripted {
    /// The HTTP status.
    pub status: u16,
    /// Extra headers (`Content-Length`, `Content-Type` and `Connection` are always sent;
    /// a `Content-Type` given here replaces the default `application/json`).
    pub headers: Vec<(String, String)>,
    /// The body (`{{authorization}}` is replaced by the request's Authorization header).
    pub body: String,
    /// How long to wait after reading the request before answering.
    pub delay: Duration,
}

impl Scripted {
    /// 200 with a chat completion whose content is `content`, finish reason `stop`, and
    /// usage 12 prompt + 7 completion tokens.
    pub fn answer(content: &str) -> Scripted {
        Scripted::completion(content, "stop")
    }

    /// 200 with a chat completion of `content` that stopped for `finish_reason`.
    pub fn completion(content: &str, finish_reason: &str) -> Scripted {
        let body = serde_json::json!({
            "id": "chatcmpl-mock",
            "object": "chat.completion",
            "created": 0,
            "model": "mock",
            "choices": [{
                "index": 0,
                "message": { "role": "assistant", "content": content },
                "finish_reason": finish_reason,
            }],
            "usage": { "prompt_tokens": 12, "completion_tokens": 7, "total_tokens": 19 },
        });
        Scripted::status(200, &body.to_string())
    }

    /// `code` with `body` as it is.
    pub fn status(code: u16, body: &str) -> Scripted {
        Scripted {
            status: code,
            headers: Vec::new(),
            body: body.to_string(),
            delay: Duration::ZERO,
        }
    }

    /// `code` with an OpenAI-style error body `{"error": {"message": ...}}`.
    pub fn error(code: u16, message: &str) -> Scripted {
        let body = serde_json::json!({ "error": { "message": message, "type": "mock" } });
        Scripted::status(code, &body.to_string())
    }

    /// The same answer with one more header.
    pub fn with_header(mut self, name: &str, value: &str) -> Scripted {
        self.headers.push((name.to_string(), value.to_string()));
        self
    }

    /// The same answer, sent `delay` after the request was read.
    pub fn delayed(mut self, delay: Duration) -> Scripted {
        self.delay = delay;
        self
    }
}

/// A request the server received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Received {
    /// `POST`, …
    pub method: String,
    /// The request target, e.g. `/v1/chat/completions`.
    pub path: String,
    /// The headers in order, names as sent.
    pub headers: Vec<(String, String)>,
    /// The body (chunked bodies decoded), lossily as UTF-8.
    pub body: String,
}

impl Received {
    /// The body as JSON (panics, showing the body, when it is not).
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body)
            .unwrap_or_else(|e| panic!("the request body is not JSON ({e}): {}", self.body))
    }

    /// The first header named `name` (case-insensitively).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

struct State {
    script: Vec<Scripted>,
    next: usize,
    received: Vec<Received>,
}

struct Shared {
    state: Mutex<State>,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panicking connection thread must not take the test's view down with it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The server; it stops when dropped.
pub struct MockServer {
    port: u16,
    shared: Arc<Shared>,
    accept: Option<JoinHandle<()>>,
}

impl MockServer {
    /// Listen on 127.0.0.1 at an ephemeral port and answer with `script`, in order.
    pub fn start(script: Vec<Scripted>) -> MockServer {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
        let port = listener.local_addr().expect("local address").port();
        listener
            .set_nonblocking(true)
            .expect("non-blocking listener");
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                script,
                next: 0,
                received: Vec::new(),
            }),
            stop: AtomicBool::new(false),
        });
        let accept_shared = Arc::clone(&shared);
        let accept = std::thread::spawn(move || accept_loop(&listener, &accept_shared));
        MockServer {
            port,
            shared,
            accept: Some(accept),
        }
    }

    /// `http://127.0.0.1:PORT/v1`.
    pub fn base_url(&self) -> String {
        format!("http://127.0.0.1:{}/v1", self.port)
    }

    /// The port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The requests received so far, in the order they were answered.
    pub fn requests(&self) -> Vec<Received> {
        self.shared.lock().received.clone()
    }

    /// How many scripted answers are left.
    pub fn remaining(&self) -> usize {
        let state = self.shared.lock();
        state.script.len().saturating_sub(state.next)
    }
}

impl Drop for MockServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(accept) = self.accept.take() {
            let _ = accept.join();
        }
    }
}

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let shared = Arc::clone(shared);
                std::thread::spawn(move || serve(stream, &shared));
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

/// Read one request, take the next scripted answer, wait, answer, close.
fn serve(stream: TcpStream, shared: &Shared) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(READ_TIMEOUT));
    let _ = stream.set_write_timeout(Some(READ_TIMEOUT));
    let Ok(read_half) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(read_half);
    let Some(received) = read_request(&mut reader) else {
        return;
    };
    let authorization = received.header("authorization").unwrap_or("").to_string();
    let scripted = {
        let mut state = shared.lock();
        let scripted = state.script.get(state.next).cloned();
        state.next += 1;
        state.received.push(received);
        scripted.unwrap_or_else(|| Scripted::error(500, "script exhausted"))
    };
    let deadline = Instant::now() + scripted.delay;
    while Instant::now() < deadline {
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        std::thread::sleep(left.min(Duration::from_millis(10)));
    }
    let body = scripted.body.replace("{{authorization}}", &authorization);
    let mut head = format!(
        "HTTP/1.1 {} {}\r\nContent-Length: {}\r\nConnection: close\r\n",
        scripted.status,
        reason(scripted.status),
        body.len()
    );
    if !scripted
        .headers
        .iter()
        .any(|(n, _)| n.eq_ignore_ascii_case("content-type"))
    {
        head.push_str("Content-Type: application/json\r\n");
    }
    for (name, value) in &scripted.headers {
        head.push_str(&format!("{name}: {value}\r\n"));
    }
    head.push_str("\r\n");
    let mut stream = stream;
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body.as_bytes());
    let _ = stream.flush();
    let _ = stream.shutdown(Shutdown::Write);
    // Let the client read everything before the socket closes (a close with unread
    // request bytes would send a reset).
    let mut sink = [0u8; 1024];
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    while matches!(stream.read(&mut sink), Ok(n) if n > 0) {}
}

/// One request, or `None` when the client closed, stalled or sent nonsense.
fn read_request(reader: &mut impl BufRead) -> Option<Received> {
    let mut head_bytes = 0usize;
    let mut line = String::new();
    let mut read_line = |reader: &mut dyn BufRead, line: &mut String| -> Option<()> {
        line.clear();
        let n = reader
            .take((MAX_HEAD_BYTES - head_bytes.min(MAX_HEAD_BYTES)) as u64)
            .read_line(line)
            .ok()?;
        head_bytes += n;
        (n > 0 && line.ends_with('\n')).then_some(())
    };
    read_line(reader, &mut line)?;
    let mut words = line.split_whitespace();
    let method = words.next()?.to_string();
    let path = words.next()?.to_string();
    let mut headers = Vec::new();
    loop {
        read_line(reader, &mut line)?;
        let text = line.trim_end_matches(['\r', '\n']);
        if text.is_empty() {
            break;
        }
        let (name, value) = text.split_once(':')?;
        headers.push((name.trim().to_string(), value.trim().to_string()));
    }
    let header = |name: &str| {
        headers
            .iter()
            .find(|(n, _): &&(String, String)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.clone())
    };
    let chunked =
        header("transfer-encoding").is_some_and(|v| v.to_ascii_lowercase().contains("chunked"));
    let body = if chunked {
        read_chunked(reader)?
    } else {
        let length: usize = match header("content-length") {
            Some(v) => v.parse().ok()?,
            None => 0,
        };
        if length > MAX_BODY_BYTES {
            return None;
        }
        let mut body = vec![0u8; length];
        reader.read_exact(&mut body).ok()?;
        body
    };
    Some(Received {
        method,
        path,
        headers,
        body: String::from_utf8_lossy(&body).into_owned(),
    })
}

fn read_chunked(reader: &mut impl BufRead) -> Option<Vec<u8>> {
    let mut body = Vec::new();
    let mut line = String::new();
    loop {
        line.clear();
        reader.take(1024).read_line(&mut line).ok()?;
        let size_text = line.trim().split(';').next()?.trim();
        let size = usize::from_str_radix(size_text, 16).ok()?;
        if size == 0 {
            // Trailers, up to the blank line.
            loop {
                line.clear();
                let n = reader.take(8192).read_line(&mut line).ok()?;
                if n == 0 || line.trim().is_empty() {
                    return Some(body);
                }
            }
        }
        if body.len() + size > MAX_BODY_BYTES {
            return None;
        }
        let start = body.len();
        body.resize(start + size, 0);
        reader.read_exact(&mut body[start..]).ok()?;
        let mut crlf = [0u8; 2];
        reader.read_exact(&mut crlf).ok()?;
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        301 => "Moved Permanently",
        302 => "Found",
        400 => "Bad Request",
        401 => "Unauthorized",
        403 => "Forbidden",
        404 => "Not Found",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        502 => "Bad Gateway",
        503 => "Service Unavailable",
        504 => "Gateway Timeout",
        _ => "Status",
    }
}
