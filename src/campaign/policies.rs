//! Which policy a campaign tests: the `--policy` argument, parsed, and the policy it makes.
//!
//! `expert`, `learned` (state-based, [`super::learned`]) and `learned-vision` (the
//! image-conditioned policy of [`super::vision`]) are built in, each with embedded weights; `openpi://HOST:PORT` and
//! `openvla+http://HOST:PORT/act` (or `https`) are clients of policy servers
//! ([`super::client`]). Every command that runs a policy (`test`, `demos`, the pipeline)
//! goes through [`PolicySpec::build`], so they accept the same policies.

use std::path::Path;

use super::client::openpi::OpenPiPolicy;
use super::client::openvla::OpenVlaPolicy;
use super::client::{ClientError, ClientOptions};
use super::episode::Policy;
use super::expert::ScriptedExpert;
use super::learned::{LearnedPolicy, Weights, builtin_weights};
use super::vision::{
    POLICY_NAME as VISION_NAME, VisionError, VisionPolicy, builtin_model, read_model,
};
use crate::fsio;

/// Largest weights file read.
pub const MAX_WEIGHTS_BYTES: u64 = 64 << 20;

/// The port openpi and OpenVLA servers listen on unless told otherwise.
pub const DEFAULT_SERVER_PORT: u16 = 8000;

/// A policy to test, as `--policy` names it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PolicySpec {
    /// The scripted, privileged expert.
    Expert,
    /// The built-in learned policy.
    Learned,
    /// The image-conditioned learned policy (weights from `train-policy --model vision`).
    LearnedVision,
    /// An openpi websocket server.
    OpenPi {
        /// Host name or address.
        host: String,
        /// Port.
        port: u16,
    },
    /// An OpenVLA REST server.
    OpenVla {
        /// The action endpoint, `http(s)://HOST:PORT/act`.
        url: String,
    },
}

impl std::fmt::Display for PolicySpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolicySpec::Expert => write!(f, "expert"),
            PolicySpec::Learned => write!(f, "learned"),
            PolicySpec::LearnedVision => write!(f, "{VISION_NAME}"),
            PolicySpec::OpenPi { host, port } => write!(f, "openpi://{host}:{port}"),
            PolicySpec::OpenVla { url } => write!(f, "openvla+{url}"),
        }
    }
}

impl PolicySpec {
    /// Parse `expert`, `learned`, `learned-vision`, `openpi://HOST[:PORT]` or `openvla+http(s)://HOST[:PORT][/PATH]`
    /// (the path defaults to `/act`, the port to 8000).
    pub fn parse(text: &str) -> Result<PolicySpec, String> {
        let usage = "choose expert, learned, learned-vision, openpi://HOST:PORT or \
                     openvla+http://HOST:PORT/act";
        match text {
            "expert" => return Ok(PolicySpec::Expert),
            "learned" => return Ok(PolicySpec::Learned),
            VISION_NAME => return Ok(PolicySpec::LearnedVision),
            _ => {}
        }
        if let Some(rest) = text.strip_prefix("openpi://") {
            let rest = rest.trim_end_matches('/');
            let (host, port) = split_host_port(rest)
                .ok_or_else(|| format!("`{text}` is not openpi://HOST:PORT"))?;
            return Ok(PolicySpec::OpenPi { host, port });
        }
        if let Some(url) = text.strip_prefix("openvla+") {
            let mut parsed = reqwest::Url::parse(url)
                .map_err(|e| format!("`{text}`: `{url}` is not a URL: {e}"))?;
            if !matches!(parsed.scheme(), "http" | "https") || parsed.host_str().is_none() {
                return Err(format!("`{text}`: write openvla+http://HOST:PORT/act"));
            }
            if parsed.port().is_none() && parsed.port_or_known_default() == Some(80) {
                // OpenVLA's server listens on 8000; a bare host means it, not port 80.
                let _ = parsed.set_port(Some(DEFAULT_SERVER_PORT));
            }
            if parsed.path() == "/" {
                parsed.set_path("/act");
            }
            return Ok(PolicySpec::OpenVla {
                url: parsed.to_string(),
            });
        }
        Err(format!("unknown policy `{text}`: {usage}"))
    }

    /// Whether this policy is a client of a server.
    pub fn is_remote(&self) -> bool {
        matches!(self, PolicySpec::OpenPi { .. } | PolicySpec::OpenVla { .. })
    }

    /// Make the policy: `weights` for the learned one (the embedded weights when `None`),
    /// `client` for servers (connecting to an openpi server reads its metadata now).
    pub fn build(
        &self,
        weights: Option<&Path>,
        client: &ClientOptions,
    ) -> Result<Box<dyn Policy + Send>, PolicyBuildError> {
        Ok(match self {
            PolicySpec::Expert => Box::new(ScriptedExpert::default()),
            PolicySpec::Learned => {
                let (weights, origin) = match weights {
                    Some(path) => (read_weights(path)?, path.display().to_string()),
                    None => (
                        builtin_weights().map_err(|problem| PolicyBuildError::Weights {
                            origin: "the embedded weights".into(),
                            problem: format!("bad policy weights: {problem}"),
                        })?,
                        "the embedded weights".to_string(),
                    ),
                };
                Box::new(LearnedPolicy::new(weights).map_err(|problem| {
                    PolicyBuildError::Weights {
                        origin,
                        problem: format!("bad policy weights: {problem}"),
                    }
                })?)
            }
            PolicySpec::LearnedVision => {
                let model = match weights {
                    Some(path) => read_model(path)?,
                    None => builtin_model()?,
                };
                Box::new(VisionPolicy::new(model)?)
            }
            PolicySpec::OpenPi { host, port } => {
                Box::new(OpenPiPolicy::connect(host, *port, client.clone())?)
            }
            PolicySpec::OpenVla { url } => Box::new(OpenVlaPolicy::new(url, client.clone())?),
        })
    }
}

/// `HOST:PORT` or `HOST` (port 8000); `[v6]:PORT` too.
fn split_host_port(text: &str) -> Option<(String, u16)> {
    if text.is_empty() || text.contains('/') || text.contains('@') {
        return None;
    }
    let (host, port) = match text.rsplit_once(':') {
        Some((host, port)) if !host.ends_with(':') => (host, port.parse().ok()?),
        _ => (text, DEFAULT_SERVER_PORT),
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    (!host.is_empty() && port != 0).then(|| (host.to_string(), port))
}

/// Why a policy could not be made.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum PolicyBuildError {
    /// The weights file does not read.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] fsio::FileError),
    /// The weights are not usable.
    #[error("{origin}: {problem}")]
    #[diagnostic(
        code(policy::weights),
        help("give a file written by `vlamotor train-policy`")
    )]
    Weights {
        /// Where they came from.
        origin: String,
        /// What is wrong.
        problem: String,
    },
    /// The vision policy's files are not usable.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Vision(#[from] VisionError),
    /// The server could not be reached or the client is misconfigured.
    #[error("{0}")]
    #[diagnostic(
        code(policy::server),
        help(
            "start the policy server first (openpi: `uv run scripts/serve_policy.py …`; OpenVLA: \
             `python vla-scripts/deploy.py`), and check the host and port"
        )
    )]
    Client(#[from] ClientError),
}

/// Read a weights file written by `vlamotor train-policy`.
pub fn read_weights(path: &Path) -> Result<Weights, PolicyBuildError> {
    let text = fsio::read_text(path, MAX_WEIGHTS_BYTES)?;
    serde_json::from_str(&text).map_err(|e| PolicyBuildError::Weights {
        origin: path.display().to_string(),
        problem: format!("not policy weights: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policy_specs_parse() {
        assert_eq!(PolicySpec::parse("expert"), Ok(PolicySpec::Expert));
        assert_eq!(
            PolicySpec::parse("learned-vision"),
            Ok(PolicySpec::LearnedVision)
        );
        assert_eq!(PolicySpec::LearnedVision.to_string(), "learned-vision");
        assert_eq!(
            PolicySpec::parse("openpi://gpu-1:8001"),
            Ok(PolicySpec::OpenPi {
                host: "gpu-1".into(),
                port: 8001
            })
        );
        assert_eq!(
            PolicySpec::parse("openpi://localhost").unwrap().to_string(),
            "openpi://localhost:8000"
        );
        assert_eq!(
            PolicySpec::parse("openvla+http://10.0.0.2")
                .unwrap()
                .to_string(),
            "openvla+http://10.0.0.2:8000/act"
        );
        assert_eq!(
            PolicySpec::parse("openvla+https://vla.example.org/v1/act")
                .unwrap()
                .to_string(),
            "openvla+https://vla.example.org/v1/act"
        );
        for bad in [
            "openpi://",
            "openpi://h:0",
            "openpi://h:x",
            "openpi://u@h:1",
            "openvla+ftp://h/act",
            "openvla",
            "pi0",
        ] {
            assert!(PolicySpec::parse(bad).is_err(), "{bad}");
        }
    }
}
