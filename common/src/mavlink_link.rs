//! A MAVLink link (dialect `common`, MAVLink 2) from an address of the
//! mavlink crate: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpin:…`,
//! `tcpout:…`, `serial:DEVICE:BAUD`.
//!
//! Framing, CRCs and message codecs are the mavlink crate's. UDP is the one
//! transport handled here, on a plain socket: the crate's `udpin` replies to
//! whoever sent the last datagram, so a stray datagram would divert the
//! set-points. Here the reply peer is chosen by the caller
//! ([`MavLink::set_peer`], once it has seen its autopilot's heartbeat), and
//! every datagram is counted — frames, MAVLink 1 frames (ignored), datagrams
//! with no valid frame. TCP and serial go through the crate's connection.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavConnection, MavHeader, MavlinkReader, MavlinkVersion, Message};
use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::Mutex;
use std::time::Duration;

pub use mavlink::dialects::common;

/// A validated MAVLink address.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MavAddress {
    pub kind: AddressKind,
    /// The part after the scheme: `HOST:PORT`, or `DEVICE:BAUD` for serial.
    pub target: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddressKind {
    UdpIn,
    UdpOut,
    TcpIn,
    TcpOut,
    Serial,
}

impl AddressKind {
    fn scheme(self) -> &'static str {
        match self {
            AddressKind::UdpIn => "udpin",
            AddressKind::UdpOut => "udpout",
            AddressKind::TcpIn => "tcpin",
            AddressKind::TcpOut => "tcpout",
            AddressKind::Serial => "serial",
        }
    }
}

impl std::fmt::Display for MavAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.kind.scheme(), self.target)
    }
}

/// Why an address was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("MAVLink address '{address}': {reason}")]
pub struct BadAddress {
    pub address: String,
    pub reason: String,
}

impl FromStr for MavAddress {
    type Err = BadAddress;
    fn from_str(s: &str) -> Result<MavAddress, BadAddress> {
        let bad = |reason: &str| BadAddress { address: s.to_string(), reason: reason.to_string() };
        let (scheme, target) = s.split_once(':').ok_or_else(|| {
            bad("expected SCHEME:TARGET, e.g. udpin:127.0.0.1:14540, tcpout:127.0.0.1:5760 or serial:/dev/ttyTHS1:921600")
        })?;
        let kind = match scheme {
            "udpin" => AddressKind::UdpIn,
            "udpout" => AddressKind::UdpOut,
            "tcpin" => AddressKind::TcpIn,
            "tcpout" => AddressKind::TcpOut,
            "serial" => AddressKind::Serial,
            _ => return Err(bad("the scheme must be udpin, udpout, tcpin, tcpout or serial")),
        };
        let (host, tail) =
            target.rsplit_once(':').ok_or_else(|| bad("expected HOST:PORT (or DEVICE:BAUD)"))?;
        if host.is_empty() {
            return Err(bad("the host (or device) is empty"));
        }
        if kind == AddressKind::Serial {
            let baud: u32 = tail.parse().map_err(|_| bad("the baud rate is not a number"))?;
            if baud == 0 {
                return Err(bad("the baud rate must be positive"));
            }
        } else {
            let port: u16 =
                tail.parse().map_err(|_| bad("the port is not a number in 0..=65535"))?;
            if port == 0 && kind != AddressKind::UdpIn && kind != AddressKind::TcpIn {
                return Err(bad("port 0 can only be listened on"));
            }
        }
        Ok(MavAddress { kind, target: target.to_string() })
    }
}

/// What arrived and what was dropped, for status lines and tests.
#[derive(Debug, Default)]
pub struct MavCounters {
    pub frames: AtomicU64,
    /// MAVLink 1 frames: valid, but not what this link speaks; ignored.
    pub mavlink1_frames: AtomicU64,
    /// Datagrams (or read errors) with no valid frame of this dialect.
    pub garbage: AtomicU64,
    pub bytes_in: AtomicU64,
    pub bytes_out: AtomicU64,
}

impl MavCounters {
    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
}

/// A received message with its sender.
#[derive(Clone, Debug)]
pub struct Received {
    pub header: MavHeader,
    pub message: MavMessage,
    /// The UDP source, when the link is UDP.
    pub from: Option<SocketAddr>,
}

enum Transport {
    Udp { socket: UdpSocket, peer: Mutex<Option<SocketAddr>>, pending: Mutex<VecDeque<Received>> },
    Stream(Box<dyn MavConnection<MavMessage> + Send + Sync>),
}

/// One MAVLink endpoint: blocking receive with a timeout, send from any thread.
pub struct MavLink {
    transport: Transport,
    system_id: u8,
    component_id: u8,
    sequence: AtomicU8,
    pub counters: MavCounters,
}

const RECV_POLL: Duration = Duration::from_millis(50);

impl MavLink {
    /// Open `address`, sending as `system_id` / `component_id`. `tcpin`
    /// blocks until a client connects.
    pub fn open(address: &MavAddress, system_id: u8, component_id: u8) -> io::Result<MavLink> {
        let transport = match address.kind {
            AddressKind::UdpIn | AddressKind::UdpOut => {
                let target = resolve(&address.target)?;
                let (socket, peer) = if address.kind == AddressKind::UdpIn {
                    (UdpSocket::bind(target)?, None)
                } else {
                    let any: SocketAddr = if target.is_ipv4() {
                        "0.0.0.0:0".parse().expect("literal")
                    } else {
                        "[::]:0".parse().expect("literal")
                    };
                    (UdpSocket::bind(any)?, Some(target))
                };
                socket.set_read_timeout(Some(RECV_POLL))?;
                Transport::Udp {
                    socket,
                    peer: Mutex::new(peer),
                    pending: Mutex::new(VecDeque::new()),
                }
            }
            _ => {
                let mut c = mavlink::connect::<MavMessage>(&address.to_string())?;
                c.set_protocol_version(MavlinkVersion::V2);
                c.set_allow_recv_any_version(true);
                Transport::Stream(Box::new(c))
            }
        };
        Ok(MavLink {
            transport,
            system_id,
            component_id,
            sequence: AtomicU8::new(0),
            counters: MavCounters::default(),
        })
    }

    /// The local UDP address (tests bind port 0).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp { socket, .. } => socket.local_addr().ok(),
            Transport::Stream(_) => None,
        }
    }

    /// Where UDP replies go from now on (udpin: the autopilot, once known).
    pub fn set_peer(&self, peer: SocketAddr) {
        if let Transport::Udp { peer: p, .. } = &self.transport {
            *lock(p) = Some(peer);
        }
    }

    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp { peer, .. } => *lock(peer),
            Transport::Stream(_) => None,
        }
    }

    /// The next MAVLink 2 message of the `common` dialect, or `None` after
    /// about 50 ms without one. Everything else is counted and dropped.
    pub fn recv(&self) -> Option<Received> {
        match &self.transport {
            Transport::Udp { socket, pending, .. } => {
                if let Some(r) = lock(pending).pop_front() {
                    return Some(r);
                }
                let mut buf = [0u8; 65_536];
                let (n, from) = socket.recv_from(&mut buf).ok()?;
                self.counters.bytes_in.fetch_add(n as u64, Ordering::Relaxed);
                let frames = self.parse_datagram(&buf[..n], from);
                let mut q = lock(pending);
                q.extend(frames);
                q.pop_front()
            }
            Transport::Stream(c) => match c.recv_frame() {
                Ok(frame) => {
                    if frame.protocol_version != MavlinkVersion::V2 {
                        self.counters.mavlink1_frames.fetch_add(1, Ordering::Relaxed);
                        return None;
                    }
                    self.counters.frames.fetch_add(1, Ordering::Relaxed);
                    Some(Received { header: frame.header, message: frame.msg, from: None })
                }
                Err(mavlink::error::MessageReadError::Io(e))
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::TimedOut
                            | io::ErrorKind::Interrupted
                    ) =>
                {
                    None
                }
                Err(mavlink::error::MessageReadError::Io(_)) => {
                    // A closed stream: do not spin.
                    std::thread::sleep(RECV_POLL);
                    None
                }
                Err(_) => {
                    self.counters.garbage.fetch_add(1, Ordering::Relaxed);
                    None
                }
            },
        }
    }

    fn parse_datagram(&self, bytes: &[u8], from: SocketAddr) -> Vec<Received> {
        let mut reader = MavlinkReader::new(bytes);
        let mut out = Vec::new();
        let mut v1 = 0;
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) if raw.version() == MavlinkVersion::V2 => {
                    // A frame whose CRC passed but whose payload does not
                    // decode is dropped like garbage.
                    let parsed =
                        MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload());
                    if let Ok(message) = parsed {
                        let header = MavHeader {
                            system_id: raw.system_id(),
                            component_id: raw.component_id(),
                            sequence: raw.sequence(),
                        };
                        out.push(Received { header, message, from: Some(from) });
                    }
                }
                Ok(_) => v1 += 1,
                Err(_) => break,
            }
        }
        self.counters.frames.fetch_add(out.len() as u64, Ordering::Relaxed);
        self.counters.mavlink1_frames.fetch_add(v1, Ordering::Relaxed);
        if out.is_empty() && v1 == 0 {
            self.counters.garbage.fetch_add(1, Ordering::Relaxed);
        }
        out
    }

    /// Send one message (MAVLink 2). Without a UDP peer yet, nothing is sent.
    pub fn send(&self, message: &MavMessage) -> io::Result<()> {
        let header = MavHeader {
            system_id: self.system_id as u32,
            component_id: self.component_id,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        match &self.transport {
            Transport::Udp { socket, peer, .. } => {
                let Some(to) = *lock(peer) else { return Ok(()) };
                let mut buf = Vec::with_capacity(280);
                mavlink::write_v2_msg(&mut buf, header, message)
                    .map_err(|e| io::Error::other(e.to_string()))?;
                socket.send_to(&buf, to)?;
                self.counters.bytes_out.fetch_add(buf.len() as u64, Ordering::Relaxed);
            }
            Transport::Stream(c) => {
                let n = c.send(&header, message).map_err(|e| io::Error::other(e.to_string()))?;
                self.counters.bytes_out.fetch_add(n as u64, Ordering::Relaxed);
            }
        }
        Ok(())
    }
}

fn resolve(target: &str) -> io::Result<SocketAddr> {
    target.to_socket_addrs()?.next().ok_or_else(|| {
        io::Error::new(io::ErrorKind::InvalidInput, format!("{target} resolves to nothing"))
    })
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavAutopilot, MavType, HEARTBEAT_DATA};

    #[test]
    fn addresses_are_checked() {
        let a: MavAddress = "udpin:127.0.0.1:14540".parse().unwrap();
        assert_eq!(a.kind, AddressKind::UdpIn);
        assert_eq!(a.to_string(), "udpin:127.0.0.1:14540");
        assert_eq!(
            "serial:/dev/ttyTHS1:921600".parse::<MavAddress>().unwrap().kind,
            AddressKind::Serial
        );
        assert_eq!(
            "tcpout:127.0.0.1:5760".parse::<MavAddress>().unwrap().kind,
            AddressKind::TcpOut
        );
        for bad in [
            "",
            "mavlink",
            "udpin",
            "udp:1.2.3.4:5",
            "udpin:127.0.0.1",
            "udpin::14540",
            "udpout:127.0.0.1:99999",
            "tcpout:127.0.0.1:0",
            "serial:/dev/tty:fast",
        ] {
            assert!(bad.parse::<MavAddress>().is_err(), "{bad}");
        }
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        })
    }

    #[test]
    fn udp_counts_garbage_and_mavlink1_and_replies_only_to_its_peer() {
        let server = MavLink::open(&"udpin:127.0.0.1:0".parse().unwrap(), 1, 191).unwrap();
        let at = server.local_addr().unwrap();
        let client = MavLink::open(&format!("udpout:{at}").parse().unwrap(), 7, 1).unwrap();
        let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
        stranger.send_to(&[0xde, 0xad, 0xbe, 0xef, 0xfd, 0x09], at).unwrap();
        let mut v1 = Vec::new();
        mavlink::write_v1_msg(&mut v1, MavHeader::default(), &heartbeat()).unwrap();
        stranger.send_to(&v1, at).unwrap();
        client.send(&heartbeat()).unwrap();
        let got = (0..20).find_map(|_| server.recv()).expect("the heartbeat");
        assert_eq!(got.header.system_id, 7);
        assert!(matches!(got.message, MavMessage::HEARTBEAT(_)));
        assert_eq!(MavCounters::get(&server.counters.garbage), 1);
        assert_eq!(MavCounters::get(&server.counters.mavlink1_frames), 1);
        assert_eq!(MavCounters::get(&server.counters.frames), 1);
        // No peer yet: nothing goes out; then only to the chosen one.
        server.send(&heartbeat()).unwrap();
        assert_eq!(MavCounters::get(&server.counters.bytes_out), 0);
        server.set_peer(got.from.unwrap());
        server.send(&heartbeat()).unwrap();
        let back = (0..20).find_map(|_| client.recv()).expect("a reply");
        assert_eq!(back.header.system_id, 1);
        assert_eq!(back.header.component_id, 191);
    }
}
