//! A client of OpenVLA's REST server (`--policy openvla+http://HOST:PORT/act`, or `https`).
//!
//! The protocol, as OpenVLA's `deploy.py` serves it: `POST /act` with a JSON body
//! `{"image": <json_numpy uint8 [H, W, 3]>, "instruction": str, "unnorm_key"?: str}`; the
//! reply is the action as a json_numpy float64 array of 7 values (or, for clients that sent
//! the body double-encoded, that JSON as a string). When inference raises, the server logs
//! the traceback and answers **HTTP 200 with the body `"error"`**: that is a server error
//! here, not an action. One request per control step.

use std::time::Duration;

use super::numpy::{json_numpy, json_to_array};
use super::{ClientError, ClientOptions, MAX_REPLY_BYTES, excerpt, version_of, with_retries};
use crate::campaign::camera::CameraRequest;
use crate::campaign::episode::{Observation, Policy, PolicyOutput};
use crate::net::{error_chain, is_timeout_io, read_bounded};
use crate::scene::{Scene, TaskSpec};

/// A policy served by OpenVLA's REST server.
pub struct OpenVlaPolicy {
    url: String,
    server: String,
    options: ClientOptions,
    http: reqwest::blocking::Client,
    version: String,
    instruction: String,
}

impl std::fmt::Debug for OpenVlaPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenVlaPolicy")
            .field("url", &self.url)
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

impl OpenVlaPolicy {
    /// A client of the server whose action endpoint is `url` (`http://HOST:PORT/act`).
    /// Nothing is sent until the first step: the REST server has no metadata to read.
    pub fn new(url: &str, options: ClientOptions) -> Result<OpenVlaPolicy, ClientError> {
        options.validate()?;
        let parsed = reqwest::Url::parse(url)
            .map_err(|e| ClientError::Config(format!("`{url}` is not a URL: {e}")))?;
        if !matches!(parsed.scheme(), "http" | "https") || parsed.host_str().is_none() {
            return Err(ClientError::Config(format!(
                "`{url}` is not an http or https URL with a host"
            )));
        }
        if !parsed.username().is_empty() || parsed.password().is_some() {
            return Err(ClientError::Config(
                "put no credentials in the policy URL".into(),
            ));
        }
        let http = reqwest::blocking::Client::builder()
            .timeout(options.timeout)
            .connect_timeout(options.timeout.min(Duration::from_secs(10)))
            .redirect(reqwest::redirect::Policy::none())
            .retry(reqwest::retry::never())
            .build()
            .map_err(|e| {
                ClientError::Config(format!(
                    "cannot set up the HTTP client: {}",
                    error_chain(&e)
                ))
            })?;
        // The model is unknown to the client; what it sends and how it reads the answer is not.
        let version = version_of("openvla", &options, parsed.path());
        Ok(OpenVlaPolicy {
            url: parsed.to_string(),
            server: format!("openvla+{parsed}"),
            options,
            http,
            version,
            instruction: String::new(),
        })
    }

    fn malformed(&self, message: impl Into<String>) -> ClientError {
        ClientError::Malformed {
            server: self.server.clone(),
            message: message.into(),
        }
    }

    /// A failed transfer: a timeout when `timed_out`, else an unreachable server.
    fn transfer_failed(&self, timed_out: bool, message: String) -> ClientError {
        if timed_out {
            ClientError::Timeout {
                server: self.server.clone(),
                after: self.options.timeout,
            }
        } else {
            ClientError::Unreachable {
                server: self.server.clone(),
                message,
            }
        }
    }

    /// The request body of `observation`.
    fn body(&self, observation: &Observation<'_>) -> Result<Vec<u8>, ClientError> {
        let image = &observation
            .images
            .ok_or_else(|| ClientError::Config("the camera image was not rendered".into()))?
            .scene;
        let mut body = serde_json::json!({
            "image": json_numpy(&image.data, image.width, image.height),
            "instruction": self.instruction,
        });
        if let Some(key) = &self.options.unnorm_key {
            body["unnorm_key"] = serde_json::Value::from(key.as_str());
        }
        serde_json::to_vec(&body)
            .map_err(|e| ClientError::Config(format!("cannot encode the request: {e}")))
    }

    /// One POST and the action it answers.
    fn exchange(&self, body: &[u8]) -> Result<Vec<f64>, ClientError> {
        let response = self
            .http
            .post(&self.url)
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .body(body.to_vec())
            .send()
            .map_err(|e| self.transfer_failed(e.is_timeout(), error_chain(&e)))?;
        let status = response.status().as_u16();
        let (bytes, complete) = read_bounded(response, MAX_REPLY_BYTES as u64).map_err(|e| {
            let message = format!("reading the reply failed: {}", error_chain(&e));
            self.transfer_failed(is_timeout_io(&e), message)
        })?;
        let text = String::from_utf8_lossy(&bytes);
        if !(200..300).contains(&status) {
            return Err(ClientError::Server {
                server: self.server.clone(),
                message: format!("HTTP {status}: {}", excerpt(&text)),
                retryable: status == 429 || status >= 500,
            });
        }
        if !complete {
            return Err(self.malformed(format!(
                "the reply is larger than {} MiB",
                MAX_REPLY_BYTES >> 20
            )));
        }
        let mut value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| self.malformed(format!("not JSON: {e}: {}", excerpt(&text))))?;
        if value.as_str() == Some("error") {
            return Err(ClientError::Server {
                server: self.server.clone(),
                message: "the server answered \"error\" (inference raised; its log has the \
                          traceback)"
                    .into(),
                retryable: false,
            });
        }
        // A double-encoded answer: the json_numpy JSON as a string.
        if let Some(inner) = value.as_str() {
            value = serde_json::from_str(inner)
                .map_err(|e| self.malformed(format!("not JSON: {e}: {}", excerpt(inner))))?;
        }
        let array = json_to_array(&value).map_err(|e| self.malformed(e))?;
        let need = self.options.convention.dimension();
        if array.data.len() < need {
            return Err(self.malformed(format!(
                "the action has {} values, {need} are needed",
                array.data.len()
            )));
        }
        Ok(array.data)
    }
}

impl Policy for OpenVlaPolicy {
    fn name(&self) -> &str {
        "openvla"
    }

    fn version(&self) -> &str {
        &self.version
    }

    fn cameras(&self) -> Option<CameraRequest> {
        Some(self.options.camera(false))
    }

    fn reset(&mut self, _scene: &Scene, task: &TaskSpec) {
        self.instruction = task.instruction.clone();
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let body = self.body(observation).map_err(|e| e.to_string())?;
        let raw = with_retries(self.options.retries, || self.exchange(&body))
            .map_err(|e| e.to_string())?;
        let action = self
            .options
            .convention
            .to_action(&raw, observation)
            .map_err(|e| format!("{}: {e}", self.server))?;
        Ok(PolicyOutput {
            action,
            latent: None,
        })
    }
}
