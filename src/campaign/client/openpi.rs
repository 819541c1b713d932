//! A client of openpi's websocket policy server (`--policy openpi://HOST:PORT`).
//!
//! The protocol, as openpi's `WebsocketPolicyServer` speaks it: on connect the server sends
//! one binary msgpack frame, its metadata; then each binary request frame (a map of
//! observation keys to msgpack-numpy arrays and the prompt string) gets one binary reply
//! frame, a map with `actions` (an action chunk, `[horizon, dim]`) and timing fields. When
//! inference raises, the server sends the traceback as a **text** frame and closes the
//! connection (code 1011). An optional `latent` array in the reply (no reference server
//! sends one) is kept as the policy's latent; its absence is normal.
//!
//! The client executes the first [`ClientOptions::replan_steps`] actions of each chunk, then
//! asks again. A dropped connection is reopened for the next attempt; the server's metadata
//! must stay what it was (a restarted server serving another checkpoint is an error, not a
//! silent mix of two policies in one campaign).

use std::collections::VecDeque;
use std::net::{TcpStream, ToSocketAddrs};

use rmpv::Value;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{HandshakeError, Message, WebSocket};

use super::numpy::{map_get, msgpack_f32, msgpack_image, msgpack_to_array};
use super::{
    ClientError, ClientOptions, MAX_REPLY_BYTES, excerpt, gripper_closed_fraction, state_vector,
    version_of, with_retries,
};
use crate::campaign::camera::CameraRequest;
use crate::campaign::episode::{Observation, Policy, PolicyOutput};
use crate::scene::{Scene, TaskSpec};

/// Deepest msgpack nesting read from a reply.
const MAX_DEPTH: usize = 64;

/// A policy served by an openpi websocket server.
pub struct OpenPiPolicy {
    host: String,
    port: u16,
    server: String,
    options: ClientOptions,
    socket: Option<WebSocket<TcpStream>>,
    metadata: Vec<u8>,
    version: String,
    instruction: String,
    plan: VecDeque<Vec<f64>>,
}

impl std::fmt::Debug for OpenPiPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenPiPolicy")
            .field("server", &self.server)
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

impl OpenPiPolicy {
    /// Connect to the server at `host:port` and read its metadata (retrying as a request
    /// would).
    pub fn connect(
        host: &str,
        port: u16,
        options: ClientOptions,
    ) -> Result<OpenPiPolicy, ClientError> {
        options.validate()?;
        let server = format!("openpi://{host}:{port}");
        let mut policy = OpenPiPolicy {
            host: host.to_string(),
            port,
            server,
            options,
            socket: None,
            metadata: Vec::new(),
            version: String::new(),
            instruction: String::new(),
            plan: VecDeque::new(),
        };
        let retries = policy.options.retries;
        let (socket, metadata) = with_retries(retries, || policy.open())?;
        policy.version = version_of(
            "openpi",
            &policy.options,
            &super::super::record::scene_digest(&String::from_utf8_lossy(&metadata)),
        );
        policy.metadata = metadata;
        policy.socket = Some(socket);
        Ok(policy)
    }

    /// The server's metadata frame, decoded.
    pub fn metadata(&self) -> Option<Value> {
        rmpv::decode::read_value_with_max_depth(&mut self.metadata.as_slice(), MAX_DEPTH).ok()
    }

    fn unreachable(&self, message: impl Into<String>) -> ClientError {
        ClientError::Unreachable {
            server: self.server.clone(),
            message: message.into(),
        }
    }

    fn malformed(&self, message: impl Into<String>) -> ClientError {
        ClientError::Malformed {
            server: self.server.clone(),
            message: message.into(),
        }
    }

    /// A text frame: the server's traceback (it closes the connection after it).
    fn traceback(&self, text: &str) -> ClientError {
        ClientError::Server {
            server: self.server.clone(),
            message: excerpt(text),
            retryable: false,
        }
    }

    /// A websocket error as a client error.
    fn socket_error(&self, e: tungstenite::Error) -> ClientError {
        match e {
            tungstenite::Error::Io(io)
                if matches!(
                    io.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                ClientError::Timeout {
                    server: self.server.clone(),
                    after: self.options.timeout,
                }
            }
            tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed => {
                self.unreachable("the server closed the connection")
            }
            tungstenite::Error::Capacity(e) => {
                self.malformed(format!("the reply is too large: {e}"))
            }
            other => self.unreachable(other.to_string()),
        }
    }

    /// A new connection and the metadata frame it starts with.
    fn open(&self) -> Result<(WebSocket<TcpStream>, Vec<u8>), ClientError> {
        let timeout = self.options.timeout;
        let addresses: Vec<_> = (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(|e| self.unreachable(format!("cannot resolve the host: {e}")))?
            .collect();
        let mut last = None;
        let mut stream = None;
        for address in &addresses {
            match TcpStream::connect_timeout(address, timeout) {
                Ok(s) => {
                    stream = Some(s);
                    break;
                }
                Err(e) => last = Some(e),
            }
        }
        let stream = stream.ok_or_else(|| {
            self.unreachable(last.map_or("the host has no address".to_string(), |e| {
                format!("cannot connect: {e}")
            }))
        })?;
        let setup = |e: std::io::Error| self.unreachable(format!("cannot set up the socket: {e}"));
        stream.set_read_timeout(Some(timeout)).map_err(setup)?;
        stream.set_write_timeout(Some(timeout)).map_err(setup)?;
        stream.set_nodelay(true).map_err(setup)?;
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_REPLY_BYTES))
            .max_frame_size(Some(MAX_REPLY_BYTES));
        let url = format!("ws://{}:{}/", self.host, self.port);
        let (mut socket, _) = tungstenite::client::client_with_config(url, stream, Some(config))
            .map_err(|e| match e {
                HandshakeError::Interrupted(_) => ClientError::Timeout {
                    server: self.server.clone(),
                    after: timeout,
                },
                HandshakeError::Failure(e) => self.socket_error(e),
            })?;
        let metadata = match self.read_frame(&mut socket)? {
            Frame::Binary(bytes) => bytes,
            Frame::Text(text) => return Err(self.traceback(&text)),
        };
        Ok((socket, metadata))
    }

    /// The next data frame (pings are answered by the socket as it reads).
    fn read_frame(&self, socket: &mut WebSocket<TcpStream>) -> Result<Frame, ClientError> {
        loop {
            match socket.read().map_err(|e| self.socket_error(e))? {
                Message::Binary(bytes) => return Ok(Frame::Binary(bytes.to_vec())),
                Message::Text(text) => return Ok(Frame::Text(text.to_string())),
                Message::Close(_) => {
                    return Err(self.unreachable("the server closed the connection"));
                }
                Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => {}
            }
        }
    }

    /// One request and its reply on the open connection (opened first when there is none).
    fn exchange(&mut self, request: &[u8]) -> Result<Value, ClientError> {
        let mut socket = match self.socket.take() {
            Some(socket) => socket,
            None => {
                let (socket, metadata) = self.open()?;
                if metadata != self.metadata {
                    return Err(ClientError::Server {
                        server: self.server.clone(),
                        message: "the server came back with other metadata: it serves another \
                                  policy than the one this campaign started with"
                            .into(),
                        retryable: false,
                    });
                }
                socket
            }
        };
        socket
            .send(Message::binary(request.to_vec()))
            .map_err(|e| self.socket_error(e))?;
        let reply = match self.read_frame(&mut socket)? {
            Frame::Binary(bytes) => bytes,
            // The server closes after an error frame: the socket is dropped here.
            Frame::Text(text) => return Err(self.traceback(&text)),
        };
        let value = rmpv::decode::read_value_with_max_depth(&mut reply.as_slice(), MAX_DEPTH)
            .map_err(|e| self.malformed(format!("not msgpack: {e}")))?;
        self.socket = Some(socket);
        Ok(value)
    }

    /// The request frame of `observation`.
    fn request(&self, observation: &Observation<'_>) -> Result<Vec<u8>, ClientError> {
        let keys = &self.options.keys;
        let mut entries = Vec::new();
        let missing = || ClientError::Config("the camera images were not rendered".into());
        if let Some(key) = &keys.image {
            let image = &observation.images.ok_or_else(missing)?.scene;
            entries.push((key, msgpack_image(&image.data, image.width, image.height)));
        }
        if let Some(key) = &keys.wrist_image {
            let image = observation
                .images
                .and_then(|i| i.wrist.as_ref())
                .ok_or_else(missing)?;
            entries.push((key, msgpack_image(&image.data, image.width, image.height)));
        }
        if let Some(key) = &keys.state {
            entries.push((
                key,
                msgpack_f32(&state_vector(observation, keys.state_layout)),
            ));
        }
        if let Some(key) = &keys.joint_position {
            entries.push((key, msgpack_f32(observation.world.arm_joints())));
        }
        if let Some(key) = &keys.gripper_position {
            entries.push((key, msgpack_f32(&[gripper_closed_fraction(observation)])));
        }
        if let Some(key) = &keys.prompt {
            entries.push((key, Value::from(self.instruction.as_str())));
        }
        let map = Value::Map(
            entries
                .into_iter()
                .map(|(k, v)| (Value::from(k.as_str()), v))
                .collect(),
        );
        let mut bytes = Vec::new();
        rmpv::encode::write_value(&mut bytes, &map)
            .map_err(|e| ClientError::Config(format!("cannot encode the observation: {e}")))?;
        Ok(bytes)
    }

    /// The action chunk and latent of a reply.
    fn read_reply(&self, reply: &Value) -> Result<Chunk, ClientError> {
        let actions = map_get(reply, "actions")
            .ok_or_else(|| self.malformed("the reply has no `actions`"))?;
        let array =
            msgpack_to_array(actions).map_err(|e| self.malformed(format!("`actions`: {e}")))?;
        let rows = array
            .rows()
            .map_err(|e| self.malformed(format!("`actions`: {e}")))?;
        let need = self.options.convention.dimension();
        if rows.is_empty() || rows[0].len() < need {
            return Err(self.malformed(format!(
                "`actions` has shape {:?}: each action needs {need} values",
                array.shape
            )));
        }
        let latent = match map_get(reply, "latent") {
            None | Some(Value::Nil) => None,
            Some(v) => Some(
                msgpack_to_array(v)
                    .map_err(|e| self.malformed(format!("`latent`: {e}")))?
                    .data
                    .iter()
                    .map(|x| *x as f32)
                    .collect(),
            ),
        };
        Ok((rows.into_iter().map(<[f64]>::to_vec).collect(), latent))
    }
}

/// The actions of a reply's chunk, and its latent when it has one.
type Chunk = (Vec<Vec<f64>>, Option<Vec<f32>>);

enum Frame {
    Binary(Vec<u8>),
    Text(String),
}

impl Policy for OpenPiPolicy {
    fn name(&self) -> &str {
        "openpi"
    }

    fn version(&self) -> &str {
        &self.version
    }

    fn cameras(&self) -> Option<CameraRequest> {
        let keys = &self.options.keys;
        (keys.image.is_some() || keys.wrist_image.is_some())
            .then(|| self.options.camera(keys.wrist_image.is_some()))
    }

    fn needs_images(&self) -> bool {
        self.plan.is_empty()
    }

    fn reset(&mut self, _scene: &Scene, task: &TaskSpec) {
        self.instruction = task.instruction.clone();
        self.plan.clear();
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let mut latent = None;
        if self.plan.is_empty() {
            let request = self.request(observation).map_err(|e| e.to_string())?;
            let retries = self.options.retries;
            let reply =
                with_retries(retries, || self.exchange(&request)).map_err(|e| e.to_string())?;
            let (rows, reply_latent) = self.read_reply(&reply).map_err(|e| e.to_string())?;
            let keep = self.options.replan_steps.min(rows.len());
            self.plan.extend(rows.into_iter().take(keep));
            latent = reply_latent;
        }
        let raw = self.plan.pop_front().ok_or("the action chunk is empty")?;
        let action = self
            .options
            .convention
            .to_action(&raw, observation)
            .map_err(|e| format!("{}: {e}", self.server))?;
        Ok(PolicyOutput { action, latent })
    }
}
