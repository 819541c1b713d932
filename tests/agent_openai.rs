//! The chat-completions client against the scripted mock server: request shape, answers,
//! retries, the request budget, timeouts, malformed answers, and that the API key never
//! shows in an error.

mod mock_openai;

use std::time::Duration;

use base64::Engine as _;
use mock_openai::{MockServer, Scripted};
use serde_json::json;
use vlamotor::agent::openai::{
    ChatClient, ChatConfig, ChatError, ChatRequest, Message, Part, ResponseFormat, Role, Usage,
    digest_bytes,
};

const KEY: &str = "sk-test-0123456789abcdef";

/// A fast configuration for `server`: 10 ms backoff, 2 s timeout, the test key.
fn config(server: &MockServer) -> ChatConfig {
    let mut config = ChatConfig::new(server.base_url(), "mock-model");
    config.api_key = Some(KEY.to_string());
    config.timeout = Duration::from_secs(2);
    config.backoff = Duration::from_millis(10);
    config.max_backoff = Duration::from_millis(100);
    config
}

fn client(config: ChatConfig) -> ChatClient {
    ChatClient::new(config).unwrap_or_else(|e| panic!("a valid configuration: {e}"))
}

fn hello() -> ChatRequest {
    ChatRequest::new(vec![Message::user("hello")])
}

/// Bytes that look like a PNG file (the client does not decode them).
fn png() -> Vec<u8> {
    let mut bytes = b"\x89PNG\r\n\x1a\n".to_vec();
    bytes.extend((0..=255u8).cycle().take(3000));
    bytes
}

#[test]
fn an_answer_is_read_and_the_request_is_what_the_api_expects() {
    let server = MockServer::start(vec![Scripted::answer("move(cup)")]);
    let mut config = config(&server);
    config.temperature = Some(0.0);
    config.max_tokens = Some(256);
    let mut client = client(config);
    let schema = json!({ "type": "object", "properties": { "steps": { "type": "array" } } });
    let request = ChatRequest {
        messages: vec![
            Message::system("You repair robot programs."),
            Message {
                role: Role::User,
                parts: vec![Part::Text("What went wrong?".into()), Part::ImagePng(png())],
            },
        ],
        response_format: ResponseFormat::JsonSchema {
            name: "repair".into(),
            schema: schema.clone(),
        },
    };
    let answer = client.complete(&request).expect("an answer");
    assert_eq!(answer.content, "move(cup)");
    assert_eq!(answer.finish_reason.as_deref(), Some("stop"));
    assert!(!answer.truncated());
    assert_eq!(
        answer.usage,
        Some(Usage {
            prompt_tokens: 12,
            completion_tokens: 7
        })
    );
    assert_eq!(answer.requests, 1);
    assert_eq!(client.requests_made(), 1);

    let received = server.requests();
    assert_eq!(received.len(), 1);
    let r = &received[0];
    assert_eq!(r.method, "POST");
    assert_eq!(r.path, "/v1/chat/completions");
    assert_eq!(r.header("authorization"), Some(&*format!("Bearer {KEY}")));
    assert_eq!(r.header("content-type"), Some("application/json"));
    let body = r.json();
    assert_eq!(body["model"], "mock-model");
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["max_tokens"], 256);
    assert_eq!(
        body["messages"][0],
        json!({ "role": "system", "content": "You repair robot programs." })
    );
    let user = &body["messages"][1];
    assert_eq!(user["role"], "user");
    assert_eq!(
        user["content"][0],
        json!({ "type": "text", "text": "What went wrong?" })
    );
    assert_eq!(user["content"][1]["type"], "image_url");
    let url = user["content"][1]["image_url"]["url"]
        .as_str()
        .expect("an image URL");
    let b64 = url
        .strip_prefix("data:image/png;base64,")
        .expect("a base64 PNG data URL");
    let decoded = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .expect("valid base64");
    assert_eq!(decoded, png());
    assert_eq!(
        body["response_format"],
        json!({
            "type": "json_schema",
            "json_schema": { "name": "repair", "strict": true, "schema": schema }
        })
    );
}

#[test]
fn free_text_sends_no_response_format_nor_unset_options() {
    let server = MockServer::start(vec![Scripted::answer("ok")]);
    let mut config = config(&server);
    config.api_key = None;
    // A trailing slash on the base URL changes nothing.
    config.base_url.push('/');
    let mut client = client(config);
    client.complete(&hello()).expect("an answer");
    let r = &server.requests()[0];
    assert_eq!(r.path, "/v1/chat/completions");
    assert_eq!(r.header("authorization"), None);
    let body = r.json();
    assert_eq!(
        body["messages"],
        json!([{ "role": "user", "content": "hello" }])
    );
    for absent in ["response_format", "temperature", "max_tokens"] {
        assert!(body.get(absent).is_none(), "{absent} sent: {body}");
    }
}

#[test]
fn a_429_with_retry_after_zero_is_retried_at_once() {
    let server = MockServer::start(vec![
        Scripted::error(429, "slow down").with_header("Retry-After", "0"),
        Scripted::answer("second time lucky"),
    ]);
    let mut config = config(&server);
    // Were Retry-After ignored, the wait would be 10 s.
    config.backoff = Duration::from_secs(10);
    config.max_backoff = Duration::from_secs(30);
    let mut client = client(config);
    let answer = client
        .complete(&hello())
        .expect("an answer after one retry");
    assert_eq!(answer.content, "second time lucky");
    assert_eq!(answer.requests, 2);
    assert_eq!(server.requests().len(), 2);
    assert_eq!(client.requests_made(), 2);
    assert!(
        answer.elapsed < Duration::from_secs(3),
        "{:?}",
        answer.elapsed
    );
}

#[test]
fn retry_after_is_capped_by_max_backoff() {
    let server = MockServer::start(vec![
        Scripted::error(503, "busy").with_header("Retry-After", "3600"),
        Scripted::answer("ok"),
    ]);
    let mut client = client(config(&server));
    let answer = client.complete(&hello()).expect("an answer");
    assert_eq!(answer.requests, 2);
    assert!(
        answer.elapsed < Duration::from_secs(3),
        "{:?}",
        answer.elapsed
    );
}

#[test]
fn server_errors_are_retried_until_the_budget_is_spent() {
    let server = MockServer::start(vec![Scripted::error(500, "boom"); 10]);
    let mut config = config(&server);
    config.max_retries = 10;
    config.max_requests = Some(3);
    let mut client = client(config);
    let error = client.complete(&hello()).expect_err("no answer");
    assert_eq!(error, ChatError::BudgetSpent { max_requests: 3 });
    assert_eq!(server.requests().len(), 3);
    assert_eq!(client.requests_made(), 3);
    // A spent budget sends nothing more.
    let again = client.complete(&hello()).expect_err("still no budget");
    assert_eq!(again, ChatError::BudgetSpent { max_requests: 3 });
    assert_eq!(server.requests().len(), 3);
}

#[test]
fn when_the_retries_run_out_first_the_last_error_is_returned() {
    let server = MockServer::start(vec![
        Scripted::error(502, "bad gateway"),
        Scripted::error(504, "gateway timeout"),
    ]);
    let mut config = config(&server);
    config.max_retries = 1;
    config.max_requests = Some(10);
    let mut client = client(config);
    let error = client.complete(&hello()).expect_err("no answer");
    assert_eq!(
        error,
        ChatError::Status {
            status: 504,
            message: "gateway timeout".into()
        }
    );
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn a_slow_server_times_out_after_the_retries() {
    let slow = Scripted::answer("too late").delayed(Duration::from_secs(1));
    let server = MockServer::start(vec![slow; 3]);
    let mut config = config(&server);
    config.timeout = Duration::from_millis(200);
    config.max_retries = 2;
    let mut client = client(config);
    let started = std::time::Instant::now();
    let error = client.complete(&hello()).expect_err("a timeout");
    assert_eq!(
        error,
        ChatError::Timeout {
            after: Duration::from_millis(200)
        }
    );
    assert_eq!(client.requests_made(), 3);
    assert_eq!(server.requests().len(), 3);
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
}

#[test]
fn an_unreachable_server_is_a_transport_error_after_the_retries() {
    let port = {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        listener.local_addr().expect("address").port()
    };
    let mut config = ChatConfig::new(format!("http://127.0.0.1:{port}/v1"), "m");
    config.backoff = Duration::from_millis(10);
    config.max_retries = 1;
    let mut client = client(config);
    let error = client.complete(&hello()).expect_err("nobody listens");
    assert!(matches!(error, ChatError::Transport(_)), "{error:?}");
    assert_eq!(client.requests_made(), 2);
}

#[test]
fn a_length_stop_is_truncated() {
    let server = MockServer::start(vec![Scripted::completion("move(cu", "length")]);
    let mut client = client(config(&server));
    let answer = client.complete(&hello()).expect("an answer");
    assert_eq!(answer.content, "move(cu");
    assert!(answer.truncated());
}

#[test]
fn garbage_is_malformed_and_not_retried() {
    let server = MockServer::start(vec![
        Scripted::status(200, "<html>not an API</html>"),
        Scripted::answer("unused"),
    ]);
    let mut client = client(config(&server));
    let error = client.complete(&hello()).expect_err("malformed");
    assert!(matches!(error, ChatError::Malformed(_)), "{error:?}");
    assert_eq!(server.requests().len(), 1);
}

#[test]
fn odd_completions_are_malformed_or_refusals() {
    let server = MockServer::start(vec![
        Scripted::status(200, r#"{"choices": []}"#),
        Scripted::status(200, r#"{"choices": [{"message": {"content": 42}}]}"#),
        Scripted::status(
            200,
            r#"{"choices": [{"message": {"content": null, "refusal": "I cannot help"}}]}"#,
        ),
        Scripted::status(200, &"x".repeat(9 * 1024 * 1024)),
    ]);
    let mut client = client(config(&server));
    for _ in 0..2 {
        let error = client.complete(&hello()).expect_err("malformed");
        assert!(matches!(error, ChatError::Malformed(_)), "{error:?}");
    }
    assert_eq!(
        client.complete(&hello()),
        Err(ChatError::Refusal("I cannot help".into()))
    );
    match client.complete(&hello()) {
        Err(ChatError::Malformed(message)) => assert!(message.contains("larger"), "{message}"),
        other => panic!("a too-large answer: {other:?}"),
    }
    assert_eq!(server.requests().len(), 4);
}

#[test]
fn a_401_is_returned_at_once() {
    let server = MockServer::start(vec![
        Scripted::error(401, "Incorrect API key provided"),
        Scripted::answer("unused"),
    ]);
    let mut client = client(config(&server));
    let error = client.complete(&hello()).expect_err("unauthorized");
    assert_eq!(
        error,
        ChatError::Status {
            status: 401,
            message: "Incorrect API key provided".into()
        }
    );
    assert_eq!(server.requests().len(), 1);
    let help = miette::Diagnostic::help(&error).map(|h| h.to_string());
    assert!(help.is_some_and(|h| h.contains("API key")));
}

#[test]
fn a_404_and_a_plain_text_400_are_not_retried() {
    let server = MockServer::start(vec![
        Scripted::status(404, "404 page not found").with_header("Content-Type", "text/plain"),
        Scripted::status(400, ""),
    ]);
    let mut client = client(config(&server));
    assert_eq!(
        client.complete(&hello()),
        Err(ChatError::Status {
            status: 404,
            message: "404 page not found".into()
        })
    );
    assert_eq!(
        client.complete(&hello()),
        Err(ChatError::Status {
            status: 400,
            message: "(no message)".into()
        })
    );
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn the_key_never_shows_in_errors_or_debug_output() {
    let echo_json = r#"{"error": {"message": "invalid key: {{authorization}}"}}"#;
    let server = MockServer::start(vec![
        Scripted::status(401, "rejected {{authorization}} here"),
        Scripted::status(403, echo_json),
        Scripted::status(500, echo_json),
        Scripted::status(500, "{{authorization}}"),
        Scripted::status(200, "not json {{authorization}}"),
        Scripted::status(
            200,
            r#"{"choices": [{"message": {"content": null, "refusal": "{{authorization}}"}}]}"#,
        ),
    ]);
    let mut config = config(&server);
    config.max_retries = 1;
    let mut client = client(config.clone());
    let mut errors = Vec::new();
    for _ in 0..5 {
        errors.push(client.complete(&hello()).expect_err("an error"));
    }
    assert_eq!(server.requests().len(), 6);
    // The server did see, and echo, the key.
    assert!(
        server
            .requests()
            .iter()
            .all(|r| r.header("authorization").is_some_and(|v| v.contains(KEY)))
    );
    for error in &errors {
        let shown = format!("{error} | {error:?}");
        assert!(!shown.contains(KEY), "the key leaked: {shown}");
        assert!(shown.contains("[redacted]"), "no echo to redact: {shown}");
    }
    for debug in [format!("{config:?}"), format!("{client:?}")] {
        assert!(!debug.contains(KEY), "the key leaked: {debug}");
        assert!(debug.contains("[redacted]"), "{debug}");
    }
}

#[test]
fn records_hold_a_digest_of_the_image_not_its_bytes() {
    let image = png();
    let message = Message::user("look").with_image_png(image.clone());
    let record = message.to_record_json();
    let text = record.to_string();
    let b64 = base64::engine::general_purpose::STANDARD.encode(&image);
    assert!(
        !text.contains(&b64[..40]),
        "image bytes in the record: {text}"
    );
    assert_eq!(
        record,
        json!({
            "role": "user",
            "content": [
                { "type": "text", "text": "look" },
                { "type": "image", "png_fnv1a64": digest_bytes(&image), "bytes": image.len() },
            ]
        })
    );
    // The API form does carry them.
    assert!(message.to_api_json().to_string().contains(&b64));
    let request = ChatRequest::new(vec![message]).with_json_schema("s", json!({}));
    let request_record = request.to_record_json().to_string();
    assert!(!request_record.contains(&b64[..40]));
    assert!(request_record.contains("json_schema"));
}

#[test]
fn bad_base_urls_are_refused() {
    for url in [
        "127.0.0.1:8080/v1",
        "ftp://example.com/v1",
        "http://",
        "http://u:p@h/v1",
    ] {
        let result = ChatClient::new(ChatConfig::new(url, "m"));
        assert!(
            matches!(result, Err(ChatError::BadConfig(_))),
            "{url}: {result:?}"
        );
    }
}
