//! The command channel of a stack (iceoryx2 request-response): `supervisor
//! ctl` sends a request, the running supervisor checks it, acts or refuses,
//! and answers in text. Fixed-size types, so they travel zero-copy.

use crate::bus::BusNode;
use crate::error::BusError;
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

pub const SERVICE: &str = "ctl";

/// What a request asks.
pub mod kind {
    pub const STATUS: u32 = 1;
    pub const SETPOINT: u32 = 2;
    pub const FORCE: u32 = 3;
    pub const STOP: u32 = 4;
    pub const RESTART: u32 = 5;
    /// What controller runs, since when.
    pub const CONTROLLER: u32 = 6;
    /// Switch to the controller file at `text`.
    pub const CONTROLLER_LOAD: u32 = 7;
    /// Set the number at the running controller file's path `text`.
    pub const SET: u32 = 8;
}

/// The longest path (a file's, or a TOML path) a request carries.
pub const REQUEST_TEXT: usize = 512;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maglev::CtlRequest")]
#[repr(C)]
pub struct CtlRequest {
    /// One of [`kind`].
    pub kind: u32,
    /// RESTART: index of the child (plant, sensor, control).
    pub target: u32,
    /// SETPOINT: gap, m; FORCE: downward force, N; SET: the value.
    pub value: f64,
    pub len: u32,
    pub _pad: u32,
    /// CONTROLLER_LOAD: the file's absolute path; SET: the TOML path.
    pub text: [u8; REQUEST_TEXT],
}

impl Default for CtlRequest {
    fn default() -> Self {
        CtlRequest {
            kind: 0,
            target: 0,
            value: 0.0,
            len: 0,
            _pad: 0,
            text: [0; REQUEST_TEXT],
        }
    }
}

impl CtlRequest {
    /// A request carrying `text`; `None` if it is longer than
    /// [`REQUEST_TEXT`] bytes.
    pub fn with_text(kind: u32, value: f64, text: &str) -> Option<CtlRequest> {
        let bytes = text.as_bytes();
        let mut r = CtlRequest {
            kind,
            value,
            len: u32::try_from(bytes.len()).ok()?,
            ..CtlRequest::default()
        };
        r.text.get_mut(..bytes.len())?.copy_from_slice(bytes);
        Some(r)
    }

    /// Its text, if it is UTF-8.
    pub fn text(&self) -> Option<&str> {
        let n = (self.len as usize).min(REQUEST_TEXT);
        std::str::from_utf8(&self.text[..n]).ok()
    }
}

pub const RESPONSE_TEXT: usize = 2048;

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("maglev::CtlResponse")]
#[repr(C)]
pub struct CtlResponse {
    /// 1: done; 0: refused, and nothing changed.
    pub ok: u32,
    pub len: u32,
    pub text: [u8; RESPONSE_TEXT],
}

impl CtlResponse {
    pub fn new(ok: bool, text: &str) -> CtlResponse {
        let mut r = CtlResponse {
            ok: u32::from(ok),
            len: 0,
            text: [0; RESPONSE_TEXT],
        };
        // Cut at a character boundary so the text stays valid UTF-8.
        let mut n = text.len().min(RESPONSE_TEXT);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        r.text[..n].copy_from_slice(&text.as_bytes()[..n]);
        r.len = n as u32;
        r
    }

    pub fn text(&self) -> &str {
        let n = (self.len as usize).min(RESPONSE_TEXT);
        std::str::from_utf8(&self.text[..n]).unwrap_or("(the answer was not UTF-8)")
    }
}

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    CtlRequest,
    (),
    CtlResponse,
    (),
>;

fn service(node: &BusNode) -> Result<Factory, BusError> {
    let name = ServiceName::new(SERVICE).map_err(|e| BusError::ServiceName {
        name: SERVICE.into(),
        detail: format!("{e:?}"),
    })?;
    node.node()
        .service_builder(&name)
        .request_response::<CtlRequest, CtlResponse>()
        .max_clients(8)
        .max_servers(1)
        .max_nodes(crate::bus::MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::Service {
            stack: node.stack().to_string(),
            topic: SERVICE,
            pattern: "request-response",
            detail: format!("{e:?}"),
        })
}

/// The supervisor's side: answers whatever is pending, never blocks.
pub struct CtlServer {
    server: Server<ipc::Service, CtlRequest, (), CtlResponse, ()>,
}

impl CtlServer {
    pub fn new(node: &BusNode) -> Result<CtlServer, BusError> {
        let server = service(node)?
            .server_builder()
            .create()
            .map_err(|e| BusError::Ctl {
                what: "server",
                detail: format!("{e:?}"),
            })?;
        Ok(CtlServer { server })
    }

    /// Answers every pending request with `handler`; returns how many.
    pub fn serve(
        &self,
        mut handler: impl FnMut(&CtlRequest) -> CtlResponse,
    ) -> Result<usize, BusError> {
        let mut n = 0;
        while let Some(active) = self.server.receive().map_err(|e| BusError::Ctl {
            what: "server receive",
            detail: format!("{e:?}"),
        })? {
            let reply = handler(&active);
            // A client that left before its answer is not our problem.
            let _ = active.send_copy(reply);
            n += 1;
        }
        Ok(n)
    }
}

/// `supervisor ctl`'s side.
pub struct CtlClient {
    client: Client<ipc::Service, CtlRequest, (), CtlResponse, ()>,
}

impl CtlClient {
    pub fn new(node: &BusNode) -> Result<CtlClient, BusError> {
        let client = service(node)?
            .client_builder()
            .create()
            .map_err(|e| BusError::Ctl {
                what: "client",
                detail: format!("{e:?}"),
            })?;
        Ok(CtlClient { client })
    }

    /// Sends `req` and waits up to `timeout` for the answer.
    pub fn call(
        &self,
        req: CtlRequest,
        timeout: Duration,
    ) -> Result<Option<CtlResponse>, BusError> {
        let pending = self.client.send_copy(req).map_err(|e| BusError::Ctl {
            what: "client send",
            detail: format!("{e:?}"),
        })?;
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(r) = pending.receive().map_err(|e| BusError::Ctl {
                what: "client receive",
                detail: format!("{e:?}"),
            })? {
                return Ok(Some(*r));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn response_text_round_trips_and_truncates_on_a_char_boundary() {
        assert_eq!(CtlResponse::new(true, "ok: 5.5 mm").text(), "ok: 5.5 mm");
        let long = "µ".repeat(RESPONSE_TEXT);
        let r = CtlResponse::new(false, &long);
        assert!(r.text().len() <= RESPONSE_TEXT && r.text().chars().all(|c| c == 'µ'));
        assert_eq!(r.ok, 0);
    }
}
