//! The Foxglove WebSocket server: a listener thread that accepts, one
//! thread per client that speaks [`super::foxglove`] over tungstenite, and
//! the bridge's side ([`FoxgloveServer::publish`]), which hands each
//! telemetry sample to every client's bounded queue without ever waiting.
//!
//! A slow client loses samples, never the bridge its pace: when a client's
//! queue is full its oldest sample makes room for the newest, and what its
//! socket does not take is buffered up to [`MAX_WRITE_BUFFER`] and then
//! dropped. Each loss is counted and the client told, at most once a
//! second, by a `status` warning. A client whose messages are not the
//! protocol's gets a `status` error; one that breaks the WebSocket protocol
//! itself is disconnected.

use super::foxglove::{self, Level, Session, SUBPROTOCOL};
use super::origin::Origins;
use super::topics::Topics;
use super::{note, Transport};
use crossbeam::channel::{self, Receiver, RecvTimeoutError, Sender, TrySendError};
use maglev_bus::samples::Telemetry;
use std::io;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::header::{ORIGIN, SEC_WEBSOCKET_PROTOCOL};
use tungstenite::http::{HeaderMap, HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// Samples a client's queue holds (0.64 s of 100 Hz telemetry).
pub const QUEUE: usize = 64;

/// Clients served at once; more are turned away.
pub const MAX_CLIENTS: usize = 16;

/// Bytes of frames a client's socket has not taken that are kept for it.
pub const MAX_WRITE_BUFFER: usize = 1 << 20;

/// The largest message a client may send (its subscriptions are small).
const MAX_CLIENT_MESSAGE: usize = 1 << 20;

/// A client that has not finished its WebSocket handshake by then is dropped.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a client thread waits for a sample before it reads its socket.
const POLL: Duration = Duration::from_millis(20);

/// At most one "messages lost" warning per client this often.
const LOSS_REPORT: Duration = Duration::from_secs(1);

/// What the bridge and one client's thread share.
#[derive(Default)]
struct Shared {
    /// The client's thread has ended: its slot can go.
    gone: AtomicBool,
    /// Samples and frames not sent to the client.
    lost: AtomicU64,
}

/// The bridge's end of one client.
struct Slot {
    tx: Sender<Arc<Telemetry>>,
    /// To drop the oldest sample when the queue is full.
    rx: Receiver<Arc<Telemetry>>,
    shared: Arc<Shared>,
}

/// What every client is told and served.
struct Served {
    topics: Arc<Topics>,
    origins: Origins,
    server_info: String,
    advertise: String,
}

/// `supervisor bridge --foxglove ADDR`.
pub struct FoxgloveServer {
    listener: Option<TcpListener>,
    origins: Origins,
    addr: SocketAddr,
    new_clients: Option<Receiver<Slot>>,
    slots: Vec<Slot>,
    active: Arc<AtomicUsize>,
}

impl FoxgloveServer {
    /// Listens on `addr` (port 0: one the system picks; see
    /// [`FoxgloveServer::local_addr`]), for clients whose pages `origins`
    /// allows.
    pub fn bind(addr: SocketAddr, origins: Origins) -> anyhow::Result<FoxgloveServer> {
        let listener = TcpListener::bind(addr).map_err(|e| {
            anyhow::anyhow!("cannot listen on {addr} for Foxglove: {e}; give another --foxglove HOST:PORT (port 0 picks a free one)")
        })?;
        let addr = listener.local_addr()?;
        Ok(FoxgloveServer {
            listener: Some(listener),
            origins,
            addr,
            new_clients: None,
            slots: Vec::new(),
            active: Arc::new(AtomicUsize::new(0)),
        })
    }

    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.active.load(Ordering::Relaxed)
    }
}

impl Transport for FoxgloveServer {
    fn start(&mut self, stack: &str, topics: Arc<Topics>) -> anyhow::Result<String> {
        let listener = self
            .listener
            .take()
            .ok_or_else(|| anyhow::anyhow!("the Foxglove server was started twice"))?;
        let session_id = format!("{}-{}", std::process::id(), maglev_bus::monotonic_ns());
        let served = Arc::new(Served {
            origins: self.origins.clone(),
            server_info: foxglove::server_info(stack, &topics, &session_id),
            advertise: foxglove::advertise(&topics),
            topics,
        });
        let (tx, rx) = channel::unbounded();
        self.new_clients = Some(rx);
        let active = self.active.clone();
        std::thread::Builder::new()
            .name("foxglove-accept".into())
            .spawn(move || accept_loop(listener, tx, served, active))
            .map_err(|e| anyhow::anyhow!("cannot start the Foxglove listener thread: {e}"))?;
        Ok(format!(
            "Foxglove WebSocket on ws://{} (Foxglove: Open connection → Foxglove WebSocket)",
            self.addr
        ))
    }

    fn publish(&mut self, t: &Telemetry) {
        if let Some(new) = &self.new_clients {
            self.slots.extend(new.try_iter());
        }
        self.slots
            .retain(|s| !s.shared.gone.load(Ordering::Relaxed));
        if self.slots.is_empty() {
            return;
        }
        let sample = Arc::new(*t);
        for s in &self.slots {
            if let Err(TrySendError::Full(sample)) = s.tx.try_send(sample.clone()) {
                // Newest wins: the oldest queued sample makes room.
                let _ = s.rx.try_recv();
                s.shared.lost.fetch_add(1, Ordering::Relaxed);
                let _ = s.tx.try_send(sample);
            }
        }
    }

    fn stop(&mut self) {
        // The clients' queues close: each says goodbye and ends.
        self.new_clients = None;
        self.slots.clear();
        let end = Instant::now() + Duration::from_secs(1);
        while self.clients() > 0 && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Whether a handshake's headers offer [`SUBPROTOCOL`].
pub fn offers_subprotocol(headers: &HeaderMap) -> bool {
    headers
        .get_all(SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL)
}

/// Accepts the handshake of a client that offers [`SUBPROTOCOL`] from a
/// page `origins` allows, with the subprotocol chosen; refuses another
/// page with 403 and a client without the subprotocol with 400, saying why.
fn negotiate(
    origins: &Origins,
    req: &Request,
    mut resp: Response,
) -> Result<Response, ErrorResponse> {
    let origin = req.headers().get(ORIGIN).map(|v| v.to_str().unwrap_or("?"));
    if !origins.allows(origin) {
        let origin = origin.unwrap_or_default();
        let mut e = ErrorResponse::new(Some(format!(
            "the web page {origin} may not open this stack's Foxglove view: only pages of this \
             host and the Foxglove app may; let it with `--foxglove-origin {origin}`\n"
        )));
        *e.status_mut() = StatusCode::FORBIDDEN;
        return Err(e);
    }
    if offers_subprotocol(req.headers()) {
        resp.headers_mut().insert(
            SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static(SUBPROTOCOL),
        );
        return Ok(resp);
    }
    let mut e = ErrorResponse::new(Some(format!(
        "this server speaks the Foxglove WebSocket protocol only: offer the subprotocol {SUBPROTOCOL}\n"
    )));
    *e.status_mut() = StatusCode::BAD_REQUEST;
    Err(e)
}

/// Marks its client gone and uncounted however its thread ends.
struct Leaving {
    shared: Arc<Shared>,
    active: Arc<AtomicUsize>,
}

impl Drop for Leaving {
    fn drop(&mut self) {
        self.shared.gone.store(true, Ordering::Relaxed);
        self.active.fetch_sub(1, Ordering::Relaxed);
    }
}

fn accept_loop(
    listener: TcpListener,
    slots: Sender<Slot>,
    served: Arc<Served>,
    active: Arc<AtomicUsize>,
) {
    for conn in listener.incoming() {
        let stream = match conn {
            Ok(s) => s,
            // A signal, or out of descriptors: go on after a pause, so that
            // a persistent error does not spin.
            Err(e) => {
                if e.kind() != io::ErrorKind::Interrupted {
                    note(&format!("accepting a Foxglove client failed: {e}"));
                    std::thread::sleep(Duration::from_millis(100));
                }
                continue;
            }
        };
        let peer = stream
            .peer_addr()
            .map_or_else(|_| "an unknown address".to_string(), |a| a.to_string());
        if active.load(Ordering::Relaxed) >= MAX_CLIENTS {
            note(&format!(
                "turned away Foxglove client {peer}: {MAX_CLIENTS} clients are connected already"
            ));
            continue;
        }
        let (tx, rx) = channel::bounded(QUEUE);
        let shared = Arc::new(Shared::default());
        active.fetch_add(1, Ordering::Relaxed);
        let leaving = Leaving {
            shared: shared.clone(),
            active: active.clone(),
        };
        let slot = Slot {
            tx,
            rx: rx.clone(),
            shared: shared.clone(),
        };
        // The bridge is gone: so is the need to accept.
        if slots.send(slot).is_err() {
            return;
        }
        let served = served.clone();
        let spawned = std::thread::Builder::new()
            .name("foxglove-client".into())
            .spawn(move || {
                let _leaving = leaving;
                match serve_client(stream, rx, &shared, &served) {
                    Ok(()) => note(&format!("Foxglove client {peer} left")),
                    Err(why) => note(&format!("Foxglove client {peer} dropped: {why}")),
                }
            });
        if let Err(e) = spawned {
            // The closure (and with it `leaving`) is dropped: the slot goes.
            note(&format!("cannot serve Foxglove client: {e}"));
        }
    }
}

/// The client's end came through a WebSocket error: a plain goodbye, or
/// why it was dropped.
fn ended(e: tungstenite::Error) -> Result<(), String> {
    use tungstenite::error::ProtocolError;
    use tungstenite::Error as E;
    match e {
        E::ConnectionClosed | E::AlreadyClosed => Ok(()),
        E::Protocol(ProtocolError::ResetWithoutClosingHandshake) => Ok(()),
        E::Io(e)
            if matches!(
                e.kind(),
                io::ErrorKind::ConnectionReset
                    | io::ErrorKind::BrokenPipe
                    | io::ErrorKind::UnexpectedEof
            ) =>
        {
            Ok(())
        }
        other => Err(other.to_string()),
    }
}

/// Writes `msg` without waiting: what the socket does not take stays in
/// the WebSocket's buffer; what the full buffer does not take is lost.
/// `Err`: the connection is over.
fn put(
    ws: &mut WebSocket<TcpStream>,
    msg: Message,
    shared: &Shared,
) -> Result<(), tungstenite::Error> {
    match ws.write(msg) {
        Ok(()) => Ok(()),
        Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => Ok(()),
        Err(tungstenite::Error::WriteBufferFull(_)) => {
            shared.lost.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(e),
    }
}

fn flush(ws: &mut WebSocket<TcpStream>) -> Result<(), tungstenite::Error> {
    match ws.flush() {
        Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => Ok(()),
        r => r,
    }
}

fn config() -> WebSocketConfig {
    WebSocketConfig::default()
        .read_buffer_size(4096)
        .write_buffer_size(64 * 1024)
        .max_write_buffer_size(MAX_WRITE_BUFFER)
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE))
}

/// One client, from its handshake to its end (it leaves, breaks the
/// protocol, or the bridge stops).
fn serve_client(
    stream: TcpStream,
    rx: Receiver<Arc<Telemetry>>,
    shared: &Shared,
    served: &Served,
) -> Result<(), String> {
    let setup = |e: io::Error| format!("cannot set up its socket: {e}");
    stream
        .set_read_timeout(Some(HANDSHAKE_TIMEOUT))
        .map_err(setup)?;
    stream
        .set_write_timeout(Some(HANDSHAKE_TIMEOUT))
        .map_err(setup)?;
    stream.set_nodelay(true).map_err(setup)?;
    let negotiate = |req: &Request, resp| negotiate(&served.origins, req, resp);
    let mut ws = tungstenite::accept_hdr_with_config(stream, negotiate, Some(config()))
        .map_err(|e| format!("WebSocket handshake failed: {e}"))?;
    // From here on nothing waits on the socket: the thread waits on its
    // queue, and reads and writes what the socket has room for.
    ws.get_mut().set_nonblocking(true).map_err(setup)?;
    converse(&mut ws, &rx, shared, served).or_else(ended)
}

/// The protocol with one connected client; `Ok`: the bridge stops.
fn converse(
    ws: &mut WebSocket<TcpStream>,
    rx: &Receiver<Arc<Telemetry>>,
    shared: &Shared,
    served: &Served,
) -> Result<(), tungstenite::Error> {
    let mut session = Session::new(served.topics.len());
    for hello in [&served.server_info, &served.advertise] {
        put(ws, Message::text(hello.as_str()), shared)?;
    }
    flush(ws)?;
    let (mut reported, mut last_report) = (0u64, Instant::now());
    loop {
        let first = match rx.recv_timeout(POLL) {
            Ok(t) => Some(t),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => {
                let bye = foxglove::status(Level::Info, "the stack ended: the bridge stops", None);
                // A goodbye, as far as the socket takes it now.
                let _ = put(ws, Message::text(bye), shared);
                let _ = ws.close(None);
                let _ = flush(ws);
                return Ok(());
            }
        };
        for t in first.into_iter().chain(rx.try_iter()) {
            session.frames(&served.topics, &t, |f| {
                put(ws, Message::binary(f.to_vec()), shared)
            })?;
        }
        loop {
            let replies = match ws.read() {
                Ok(Message::Text(text)) => session.on_text(text.as_str()),
                Ok(Message::Binary(data)) => vec![session.on_binary(&data)],
                // Pings are answered by tungstenite; a close is completed by
                // the next read, which then ends the connection.
                Ok(_) => continue,
                Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            };
            for r in replies {
                put(ws, Message::text(r), shared)?;
            }
        }
        let lost = shared.lost.load(Ordering::Relaxed);
        if lost > reported && last_report.elapsed() >= LOSS_REPORT {
            let text = format!(
                "{lost} messages not sent: this client reads slower than the stack's telemetry arrives (the newest are kept)"
            );
            let status = foxglove::status(Level::Warning, &text, Some("maglev.lost"));
            put(ws, Message::text(status), shared)?;
            (reported, last_report) = (lost, Instant::now());
        }
        flush(ws)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::registry::{DefaultRig, Presentation};
    use maglev::rigs::RigRecording;
    use tungstenite::client::IntoClientRequest;

    fn client(addr: SocketAddr) -> WebSocket<TcpStream> {
        let stream = TcpStream::connect(addr).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(60)))
            .unwrap();
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut().insert(
            SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static(SUBPROTOCOL),
        );
        tungstenite::client(req, stream).unwrap().0
    }

    fn text(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
        loop {
            if let Message::Text(t) = ws.read().unwrap() {
                return serde_json::from_str(t.as_str()).unwrap();
            }
        }
    }

    fn subscribe_all(ws: &mut WebSocket<TcpStream>, n: usize) {
        let subs: Vec<serde_json::Value> = (0..n)
            .map(|i| serde_json::json!({ "id": i, "channelId": i + 1 }))
            .collect();
        let msg = serde_json::json!({ "op": "subscribe", "subscriptions": subs });
        ws.send(Message::text(msg.to_string())).unwrap();
    }

    fn sample(t_s: f64) -> Telemetry {
        let mut t = Telemetry {
            len: DefaultRig::COLUMNS.len() as u32,
            ..Telemetry::default()
        };
        t.values[..DefaultRig::COLUMNS.len()].fill(1.0);
        t.values[0] = t_s;
        t
    }

    /// Publishing goes at the bridge's pace whatever a client does: one
    /// that never reads loses messages (counted), one that reads gets the
    /// newest, and both end when the server stops.
    #[test]
    fn a_client_that_never_reads_costs_only_its_own_messages() {
        let mut srv =
            FoxgloveServer::bind("127.0.0.1:0".parse().unwrap(), Origins::default()).unwrap();
        let addr = srv.local_addr();
        let topics = Arc::new(Topics::of(Presentation::of::<DefaultRig>()));
        let n = topics.len();
        let said = srv.start("unit", topics).unwrap();
        assert!(said.contains(&format!("ws://{addr}")), "{said}");
        let mut fast = client(addr);
        assert_eq!(text(&mut fast)["op"], "serverInfo");
        assert_eq!(text(&mut fast)["op"], "advertise");
        subscribe_all(&mut fast, n);
        let mut stuck = client(addr);
        subscribe_all(&mut stuck, n);
        // Both are registered (and subscribed: a sample reaches the fast one).
        let mut t = 0.0;
        loop {
            srv.publish(&sample(t));
            t += 1.0;
            if srv.slots.len() == 2 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let newest = 1e6;
        let reader = std::thread::spawn(move || {
            let mut frames = 0u64;
            loop {
                if let Message::Binary(b) = fast.read().unwrap() {
                    frames += 1;
                    let (_, ts, _) = foxglove::parse_message_data(&b).unwrap();
                    if ts == super::super::topics::timestamp_ns(newest) {
                        return (frames, fast);
                    }
                }
            }
        });
        // Far more than the stuck client's buffers hold.
        for _ in 0..50_000 {
            srv.publish(&sample(t));
            t += 1.0;
        }
        std::thread::sleep(Duration::from_millis(200));
        srv.publish(&sample(newest));
        let (frames, _fast) = reader.join().unwrap();
        assert!(frames > 0);
        let lost: Vec<u64> = srv
            .slots
            .iter()
            .map(|s| s.shared.lost.load(Ordering::Relaxed))
            .collect();
        assert!(lost[1] > 0, "the stuck client lost nothing: {lost:?}");
        srv.stop();
        let end = Instant::now() + Duration::from_secs(30);
        while srv.clients() > 0 && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(srv.clients(), 0);
        drop(stuck);
    }

    #[test]
    fn the_subprotocol_must_be_offered() {
        let mut h = HeaderMap::new();
        assert!(!offers_subprotocol(&h));
        h.append(SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_static("other"));
        assert!(!offers_subprotocol(&h));
        h.append(
            SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static("x, foxglove.websocket.v1 ,y"),
        );
        assert!(offers_subprotocol(&h));
        let mut h = HeaderMap::new();
        h.insert(
            SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static("foxglove.websocket.v1"),
        );
        assert!(offers_subprotocol(&h));
    }

    /// A foreign web page's handshake is refused with 403 and the flag
    /// that would let it; the same page once allowed, and a loopback page,
    /// get the protocol's greeting.
    #[test]
    fn a_foreign_web_page_is_refused_at_the_handshake() {
        let allowed = Origins::parse(&["https://studio.example.com".into()]).unwrap();
        let mut srv = FoxgloveServer::bind("127.0.0.1:0".parse().unwrap(), allowed).unwrap();
        let addr = srv.local_addr();
        let topics = Arc::new(Topics::of(Presentation::of::<DefaultRig>()));
        srv.start("origin", topics).unwrap();
        let handshake = |origin: &str| {
            let stream = TcpStream::connect(addr).unwrap();
            stream
                .set_read_timeout(Some(Duration::from_secs(60)))
                .unwrap();
            let mut req = format!("ws://{addr}").into_client_request().unwrap();
            let h = req.headers_mut();
            h.insert(
                SEC_WEBSOCKET_PROTOCOL,
                HeaderValue::from_static(SUBPROTOCOL),
            );
            h.insert(ORIGIN, HeaderValue::from_str(origin).unwrap());
            tungstenite::client(req, stream).map_err(Box::new)
        };
        match handshake("https://evil.example").map_err(|e| *e) {
            Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
                assert_eq!(r.status(), StatusCode::FORBIDDEN);
                let body = String::from_utf8_lossy(r.body().as_deref().unwrap_or_default());
                assert!(
                    body.contains("--foxglove-origin https://evil.example"),
                    "{body}"
                );
            }
            Err(e) => panic!("not refused as a foreign page: {e}"),
            Ok(_) => panic!("a foreign page was served"),
        }
        for origin in ["https://studio.example.com", "http://localhost:3000"] {
            let (mut ws, _) = handshake(origin).unwrap_or_else(|e| panic!("{origin}: {e}"));
            assert_eq!(text(&mut ws)["op"], "serverInfo", "{origin}");
        }
        srv.stop();
    }

    #[test]
    fn a_port_in_use_is_refused_with_what_to_do() {
        let a = FoxgloveServer::bind("127.0.0.1:0".parse().unwrap(), Origins::default()).unwrap();
        assert_ne!(a.local_addr().port(), 0);
        let e = FoxgloveServer::bind(a.local_addr(), Origins::default())
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("cannot listen") && e.contains("--foxglove"),
            "{e}"
        );
    }
}
