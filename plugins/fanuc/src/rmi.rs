//! A client for FANUC's Remote Motion Interface (RMI, controller option R912), after the
//! protocol in FANUC's manual B-84184EN: one JSON object per line (`\r\n`) over TCP.
//!
//! - `FRC_Connect` on the well-known port (16001) answers the port of the session, where
//!   every other packet goes.
//! - Commands (`"Command"`) are answered at once, instructions (`"Instruction"`, with
//!   consecutive `SequenceID`s from 1 after each `FRC_Initialize`) when they complete, so
//!   replies interleave; the controller buffers a few instructions ahead (8).
//! - Every reply carries `ErrorID`, 0 when all is well.
//!
//! One command is outstanding at a time, so a command's reply is the next reply with its
//! name; instruction completions that arrive meanwhile are kept in order. A completion out
//! of order (a skipped or unknown sequence id) is a protocol error, never ignored.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// What went wrong talking to the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum RmiError {
    /// The connection could not be made, or broke.
    Connection(String),
    /// The controller answered a packet with a non-zero `ErrorID`.
    Controller {
        /// The packet it refused (`FRC_LinearMotion`).
        packet: String,
        /// Its sequence id, for an instruction.
        sequence: Option<u32>,
        /// The controller's error code.
        code: u64,
    },
    /// The controller's reply did not fit the protocol.
    Protocol(String),
    /// No reply in time.
    Timeout(String),
    /// The controller reported a system fault or ended the session (`FRC_SystemFault`,
    /// `FRC_Terminate`).
    Fault(String),
}

impl std::fmt::Display for RmiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RmiError::Connection(why) => write!(f, "RMI connection: {why}"),
            RmiError::Controller {
                packet,
                sequence,
                code,
            } => {
                write!(f, "the controller refused {packet}")?;
                if let Some(sequence) = sequence {
                    write!(f, " (sequence {sequence})")?;
                }
                write!(f, ": error {code}")?;
                if let Some(meaning) = error_meaning(*code) {
                    write!(f, " ({meaning})")?;
                }
                Ok(())
            }
            RmiError::Protocol(why) => write!(f, "RMI protocol: {why}"),
            RmiError::Timeout(what) => write!(f, "RMI: no answer to {what} in time"),
            RmiError::Fault(what) => write!(f, "RMI: {what}"),
        }
    }
}

impl std::error::Error for RmiError {}

/// The meanings of RMI's error codes (B-84184EN, "RMI error codes"; the codes are the
/// controller's alarm RMIT-001 … numbered from 2556929).
pub fn error_meaning(code: u64) -> Option<&'static str> {
    const MEANINGS: [&str; 53] = [
        "internal system error",
        "invalid UTool number",
        "invalid UFrame number",
        "invalid position register",
        "invalid speed override",
        "cannot execute TP program",
        "controller servo is off",
        "cannot execute TP program (duplicate)",
        "RMI is not running",
        "TP program is not paused",
        "cannot resume TP program",
        "cannot reset controller",
        "invalid RMI command",
        "RMI command failed",
        "invalid controller state",
        "please cycle power",
        "invalid payload schedule",
        "invalid motion option",
        "invalid vision register",
        "invalid RMI instruction",
        "invalid value",
        "invalid text string",
        "invalid position data",
        "RMI is in HOLD state",
        "remote device disconnected",
        "robot is already connected",
        "wait for command done",
        "wait for instruction done",
        "invalid sequence id number",
        "invalid speed type",
        "invalid speed value",
        "invalid term type",
        "invalid term value",
        "invalid LCB port type",
        "invalid ACC value",
        "invalid destination position",
        "invalid VIA position",
        "invalid port number",
        "invalid group number",
        "invalid group mask",
        "joint motion with COORD",
        "incremental motion with COORD",
        "robot is in single step mode",
        "invalid position data type",
        "ready for ASCII packet",
        "ASCII conversion failed",
        "invalid ASCII instruction",
        "invalid number of groups",
        "invalid instruction packet",
        "invalid ASCII string packet",
        "invalid ASCII string size",
        "invalid application tool",
        "invalid call program name",
    ];
    code.checked_sub(2_556_929)
        .and_then(|i| usize::try_from(i).ok())
        .and_then(|i| MEANINGS.get(i).copied())
}

/// The first RMI error code (`internal system error`); the others follow it.
pub const FIRST_ERROR_CODE: u64 = 2_556_929;

/// An instruction sent and not yet completed.
#[derive(Debug, Clone)]
struct Pending {
    sequence: u32,
    name: String,
}

/// One RMI session.
pub struct Rmi {
    stream: TcpStream,
    replies: mpsc::Receiver<Result<Value, RmiError>>,
    /// Instruction completions read while waiting for a command's reply.
    completions: VecDeque<Value>,
    pending: VecDeque<Pending>,
    next_sequence: u32,
    timeout: Duration,
    /// The controller's `MajorVersion`, `MinorVersion`.
    pub version: (u64, u64),
    /// Where the session is.
    pub session: SocketAddr,
    broken: Option<RmiError>,
}

fn line(packet: &Value) -> Vec<u8> {
    let mut bytes = packet.to_string().into_bytes();
    bytes.extend_from_slice(b"\r\n");
    bytes
}

fn error_id(reply: &Value) -> Result<u64, RmiError> {
    reply
        .get("ErrorID")
        .and_then(Value::as_u64)
        .ok_or_else(|| RmiError::Protocol(format!("a reply without `ErrorID`: {reply}")))
}

fn connect_stream(addr: SocketAddr, timeout: Duration) -> Result<TcpStream, RmiError> {
    let stream = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| RmiError::Connection(format!("cannot connect to {addr}: {e}")))?;
    stream
        .set_nodelay(true)
        .map_err(|e| RmiError::Connection(format!("{addr}: {e}")))?;
    Ok(stream)
}

/// Reads `\r\n`-terminated JSON lines until the stream ends.
fn read_replies(stream: TcpStream, replies: mpsc::Sender<Result<Value, RmiError>>) {
    let peer = stream
        .peer_addr()
        .map_or_else(|_| "the controller".to_string(), |a| a.to_string());
    let mut reader = BufReader::new(stream);
    let mut buffer = Vec::new();
    loop {
        buffer.clear();
        let reply = match reader.read_until(b'\n', &mut buffer) {
            Ok(0) => Err(RmiError::Connection(format!(
                "{peer} closed the connection"
            ))),
            Ok(_) => {
                let text = String::from_utf8_lossy(&buffer);
                let text = text.trim();
                if text.is_empty() {
                    continue;
                }
                serde_json::from_str::<Value>(text)
                    .map_err(|e| RmiError::Protocol(format!("not JSON ({e}): {text}")))
            }
            Err(e) => Err(RmiError::Connection(format!("reading from {peer}: {e}"))),
        };
        let end = matches!(reply, Err(RmiError::Connection(_)));
        if replies.send(reply).is_err() || end {
            return;
        }
    }
}

impl Rmi {
    /// Connects: `FRC_Connect` at `host:port`, then the session's port on the same host.
    /// `timeout` bounds each reply from here on.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<Rmi, RmiError> {
        let addr = (host, port)
            .to_socket_addrs()
            .map_err(|e| RmiError::Connection(format!("cannot resolve `{host}`: {e}")))?
            .next()
            .ok_or_else(|| RmiError::Connection(format!("`{host}` has no address")))?;
        let mut first = connect_stream(addr, timeout)?;
        first
            .set_read_timeout(Some(timeout))
            .map_err(|e| RmiError::Connection(e.to_string()))?;
        first
            .write_all(&line(&json!({"Communication": "FRC_Connect"})))
            .map_err(|e| RmiError::Connection(format!("{addr}: {e}")))?;
        let mut answer = Vec::new();
        BufReader::new(&first)
            .read_until(b'\n', &mut answer)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
                    RmiError::Timeout(format!("FRC_Connect at {addr}"))
                }
                _ => RmiError::Connection(format!("{addr}: {e}")),
            })?;
        let reply: Value = serde_json::from_slice(&answer).map_err(|e| {
            RmiError::Protocol(format!(
                "FRC_Connect's reply is not JSON ({e}): {}",
                String::from_utf8_lossy(&answer).trim()
            ))
        })?;
        let code = error_id(&reply)?;
        if code != 0 {
            return Err(RmiError::Controller {
                packet: "FRC_Connect".to_string(),
                sequence: None,
                code,
            });
        }
        let session_port = reply
            .get("PortNumber")
            .and_then(Value::as_u64)
            .and_then(|p| u16::try_from(p).ok())
            .ok_or_else(|| {
                RmiError::Protocol(format!("FRC_Connect's reply has no `PortNumber`: {reply}"))
            })?;
        let version = (
            reply
                .get("MajorVersion")
                .and_then(Value::as_u64)
                .unwrap_or(0),
            reply
                .get("MinorVersion")
                .and_then(Value::as_u64)
                .unwrap_or(0),
        );
        drop(first);
        let session = SocketAddr::new(addr.ip(), session_port);
        let stream = connect_stream(session, timeout)?;
        let reader = stream
            .try_clone()
            .map_err(|e| RmiError::Connection(e.to_string()))?;
        let (sender, replies) = mpsc::channel();
        std::thread::Builder::new()
            .name("drom-rmi-reader".to_string())
            .spawn(move || read_replies(reader, sender))
            .map_err(|e| RmiError::Connection(format!("cannot start the reader: {e}")))?;
        Ok(Rmi {
            stream,
            replies,
            completions: VecDeque::new(),
            pending: VecDeque::new(),
            next_sequence: 1,
            timeout,
            version,
            session,
            broken: None,
        })
    }

    /// Whether the session failed (a dropped connection, a fault): it cannot be used again.
    pub fn broken(&self) -> Option<&RmiError> {
        self.broken.as_ref()
    }

    fn fail(&mut self, error: RmiError) -> RmiError {
        if matches!(error, RmiError::Connection(_) | RmiError::Fault(_)) {
            self.broken = Some(error.clone());
        }
        error
    }

    fn send(&mut self, packet: &Value) -> Result<(), RmiError> {
        if let Some(error) = &self.broken {
            return Err(error.clone());
        }
        let bytes = line(packet);
        self.stream.write_all(&bytes).map_err(|e| {
            let error = RmiError::Connection(format!("writing to {}: {e}", self.session));
            self.fail(error)
        })
    }

    /// The next reply, or `None` at `deadline`.
    fn receive(&mut self, deadline: Instant) -> Result<Option<Value>, RmiError> {
        let wait = deadline.saturating_duration_since(Instant::now());
        match self.replies.recv_timeout(wait) {
            Ok(Ok(reply)) => {
                if let Some(name) = reply.get("Communication").and_then(Value::as_str)
                    && matches!(name, "FRC_SystemFault" | "FRC_Terminate")
                {
                    let what = match name {
                        "FRC_SystemFault" => format!(
                            "the controller reported a system fault (FRC_SystemFault{}); clear it on the teach pendant, then reconnect",
                            reply
                                .get("SequenceID")
                                .map_or(String::new(), |s| format!(" at sequence {s}"))
                        ),
                        _ => "the controller ended the session (FRC_Terminate)".to_string(),
                    };
                    return Err(self.fail(RmiError::Fault(what)));
                }
                Ok(Some(reply))
            }
            Ok(Err(error)) => Err(self.fail(error)),
            Err(mpsc::RecvTimeoutError::Timeout) => Ok(None),
            Err(mpsc::RecvTimeoutError::Disconnected) => Err(self.fail(RmiError::Connection(
                "the reader thread stopped".to_string(),
            ))),
        }
    }

    /// Sends a command (`{"Command": "FRC_…", …}`) and waits for its reply.
    pub fn command(&mut self, packet: Value) -> Result<Value, RmiError> {
        let name = packet
            .get("Command")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        self.send(&packet)?;
        let deadline = Instant::now() + self.timeout;
        loop {
            let Some(reply) = self.receive(deadline)? else {
                return Err(RmiError::Timeout(name));
            };
            if reply.get("Instruction").is_some() {
                self.completions.push_back(reply);
                continue;
            }
            if reply.get("Command").and_then(Value::as_str) == Some(name.as_str()) {
                let code = error_id(&reply)?;
                if code != 0 {
                    return Err(RmiError::Controller {
                        packet: name,
                        sequence: None,
                        code,
                    });
                }
                return Ok(reply);
            }
            return Err(RmiError::Protocol(format!(
                "waiting for the reply to {name}, the controller sent: {reply}"
            )));
        }
    }

    /// Sends an instruction (`{"Instruction": "FRC_…", …}`) with the next sequence id,
    /// which it returns; its completion comes through [`Rmi::next_completion`].
    pub fn instruction(&mut self, mut packet: Value) -> Result<u32, RmiError> {
        let sequence = self.next_sequence;
        let name = packet
            .get("Instruction")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        if let Some(fields) = packet.as_object_mut() {
            fields.insert("SequenceID".to_string(), json!(sequence));
        }
        self.send(&packet)?;
        self.next_sequence = self.next_sequence.wrapping_add(1).max(1);
        self.pending.push_back(Pending { sequence, name });
        Ok(sequence)
    }

    /// Waits at most `wait` for the oldest instruction in flight to complete; its
    /// sequence id, or `None` when it has not yet.
    pub fn next_completion(&mut self, wait: Duration) -> Result<Option<u32>, RmiError> {
        let reply = match self.completions.pop_front() {
            Some(reply) => reply,
            None => {
                let Some(reply) = self.receive(Instant::now() + wait)? else {
                    return Ok(None);
                };
                if reply.get("Instruction").is_none() {
                    return Err(RmiError::Protocol(format!(
                        "a reply nothing asked for: {reply}"
                    )));
                }
                reply
            }
        };
        let sequence = reply
            .get("SequenceID")
            .and_then(Value::as_u64)
            .and_then(|s| u32::try_from(s).ok())
            .ok_or_else(|| {
                RmiError::Protocol(format!(
                    "an instruction's reply without `SequenceID`: {reply}"
                ))
            })?;
        let Some(expected) = self.pending.front().cloned() else {
            return Err(RmiError::Protocol(format!(
                "the controller completed sequence {sequence}, but none is in flight"
            )));
        };
        let code = error_id(&reply)?;
        if code != 0 {
            self.pending.retain(|p| p.sequence != sequence);
            return Err(RmiError::Controller {
                packet: reply
                    .get("Instruction")
                    .and_then(Value::as_str)
                    .unwrap_or(&expected.name)
                    .to_string(),
                sequence: Some(sequence),
                code,
            });
        }
        if sequence != expected.sequence {
            return Err(RmiError::Protocol(format!(
                "the controller completed sequence {sequence} while {} ({}) was the oldest in flight: an instruction was skipped",
                expected.sequence, expected.name
            )));
        }
        self.pending.pop_front();
        Ok(Some(sequence))
    }

    /// After `FRC_Initialize` the controller counts sequence ids from 1 again, and
    /// nothing is in flight.
    pub fn restart_sequence(&mut self) {
        self.next_sequence = 1;
        self.pending.clear();
        self.completions.clear();
    }

    /// Ends the session politely (`FRC_Disconnect`), waiting briefly for the reply.
    pub fn disconnect(&mut self) {
        if self.broken.is_some() {
            return;
        }
        if self
            .send(&json!({"Communication": "FRC_Disconnect"}))
            .is_ok()
        {
            let deadline = Instant::now() + Duration::from_millis(500).min(self.timeout);
            while let Ok(Some(reply)) = self.receive(deadline) {
                if reply.get("Communication").and_then(Value::as_str) == Some("FRC_Disconnect") {
                    break;
                }
            }
        }
        self.broken = Some(RmiError::Connection("disconnected".to_string()));
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}

impl Drop for Rmi {
    fn drop(&mut self) {
        self.disconnect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_codes_name_their_meaning() {
        assert_eq!(error_meaning(2_556_929), Some("internal system error"));
        assert_eq!(error_meaning(2_556_957), Some("invalid sequence id number"));
        assert_eq!(error_meaning(2_556_981), Some("invalid call program name"));
        assert_eq!(error_meaning(2_556_982), None);
        assert_eq!(error_meaning(7), None);
        let error = RmiError::Controller {
            packet: "FRC_LinearMotion".to_string(),
            sequence: Some(4),
            code: 2_556_964,
        };
        assert_eq!(
            error.to_string(),
            "the controller refused FRC_LinearMotion (sequence 4): error 2556964 (invalid destination position)"
        );
    }
}
