//! Zenoh link helpers: open a session from the command-line flags every rrtqx
//! binary shares, and typed publishers, subscribers, queryables and queries
//! that encode and decode through [`crate::msg`].
//!
//! Session configuration, in order: zenoh defaults (peer mode, multicast
//! scouting on — the Wi-Fi case), then `--zenoh-config FILE` (JSON5), then
//! explicit `--listen` / `--connect` endpoints. Giving any endpoint turns
//! multicast scouting off (you said where your peers are); gossip scouting
//! stays on so peers learn each other's locators through the ones they
//! connect to (DEPENDENCIES.md: zenoh peers do not forward for each other).
//!
//! A payload that does not decode is counted per key and kind, and the first
//! of each (key, kind) is logged; it never reaches the callback.

use crate::keys::{BadVehicleId, Keys, Role};
use crate::link_faults::FaultyDelivery;
use crate::msg::{self, DecodeError, Message};
use std::collections::HashMap;
use std::marker::PhantomData;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// The flags every binary takes.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct LinkArgs {
    /// Zenoh configuration file (JSON5); the flags below apply on top of it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable). Any
    /// explicit endpoint turns multicast scouting off.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint of a peer or router to connect to (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Vehicle id: every key is under rrtqx/<vehicle-id>/.
    #[arg(long, value_name = "ID", default_value = "uav1")]
    pub vehicle_id: String,
    /// Never drop a message when a queue is full: publishers block instead.
    /// Lockstep runs turn it on (a dropped status or state would change
    /// what a run reports); real-time flights keep dropping stale control.
    #[arg(long)]
    pub lossless: bool,
    /// A lockstep session (set by `--lockstep`, not a flag of its own):
    /// Zenoh's low-latency unicast transport, which writes each message
    /// from the caller's thread on one in-order stream. A lockstep state's
    /// round trip is two hops, so this is most of a run's speed (lab
    /// flight ~19× → ~23× real time). It has no priorities (one stream
    /// keeps the send order, which lockstep needs more) and no
    /// fragmentation: a message must fit one 64 KiB batch (the largest,
    /// a tree snapshot of 2 000 edges, is ~35 kB). Real-time flights keep
    /// the default transport and its priorities.
    #[arg(skip)]
    pub lockstep: bool,
    /// For tests only: lose, duplicate and delay what this process
    /// receives on its subscriptions, e.g. drop=0.2,jitter_ms=50 (keys:
    /// drop, duplicate, delay_ms, jitter_ms, seed). Not with lockstep.
    #[arg(long, value_name = "SPEC")]
    pub link_faults: Option<crate::link_faults::LinkFaults>,
}

/// A tracing directive that silences Zenoh's report of a refused duplicate
/// link: with gossip scouting two peers may open a link to each other at
/// the same moment, and a low-latency (lockstep) transport, which has one
/// link, refuses the second with an ERROR although the session is fine.
/// A peer that cannot be reached is reported by rrtqx itself.
pub const QUIET_DUPLICATE_LINKS: &str = "zenoh_transport::unicast::establishment::open=off";

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    VehicleId(#[from] BadVehicleId),
    #[error("zenoh config {path}: {reason}")]
    ConfigFile { path: String, reason: String },
    #[error("zenoh config {key}: {reason}")]
    Config { key: String, reason: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("no reply on {key} within {timeout_ms} ms")]
    NoReply { key: String, timeout_ms: u64 },
    #[error("reply on {key}: {source}")]
    BadReply { key: String, source: DecodeError },
}

impl LinkError {
    /// The user's to fix (a flag, a configuration file), not the network's.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            LinkError::VehicleId(_) | LinkError::ConfigFile { .. } | LinkError::Config { .. }
        )
    }
}

fn zerr(e: zenoh::Error) -> LinkError {
    LinkError::Zenoh(e.to_string())
}

/// The quality of service classes of DESIGN.md §3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Qos {
    /// vehicle/state, vehicle/setpoint: RealTime, express, drop when congested.
    Control,
    /// nav, map/edit, map/state, pace: InteractiveHigh, never dropped.
    Command,
    /// vehicle/command: RealTime and express like the set-points, so a
    /// command sent before a set-point is never overtaken by it (lockstep
    /// applies both at the same state), and never dropped.
    VehicleCommand,
    /// status, plan: Data, dropped when congested.
    Status,
    /// tree, learning, tracked visuals: DataLow, dropped when congested.
    Telemetry,
}

impl Qos {
    fn priority(self) -> Priority {
        match self {
            Qos::Control | Qos::VehicleCommand => Priority::RealTime,
            Qos::Command => Priority::InteractiveHigh,
            Qos::Status => Priority::Data,
            Qos::Telemetry => Priority::DataLow,
        }
    }
    fn congestion(self) -> CongestionControl {
        match self {
            Qos::Command | Qos::VehicleCommand => CongestionControl::Block,
            _ => CongestionControl::Drop,
        }
    }
}

/// Build the Zenoh configuration the flags describe.
pub fn config(args: &LinkArgs) -> Result<zenoh::Config, LinkError> {
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| LinkError::ConfigFile {
            path: path.display().to_string(),
            reason: without_source_locations(&e.to_string()),
        })?,
        None => {
            let mut c = zenoh::Config::default();
            set(&mut c, "mode", "\"peer\"")?;
            c
        }
    };
    let json_list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    for (flag, list) in [("listen", &args.listen), ("connect", &args.connect)] {
        for e in list.iter() {
            check_endpoint(e).map_err(|reason| LinkError::Config {
                key: format!("--{flag} {e}"),
                reason: reason.into(),
            })?;
        }
    }
    if !args.listen.is_empty() {
        set(&mut config, "listen/endpoints", &json_list(&args.listen))?;
    }
    if !args.connect.is_empty() {
        set(&mut config, "connect/endpoints", &json_list(&args.connect))?;
        // A peer that is not up yet (or came back) is tried again within
        // 0.1 s, then at most 1 s apart (Zenoh's default: 1 s, then 4 s).
        set(&mut config, "connect/retry", "{period_init_ms: 100, period_max_ms: 1000}")?;
        if args.listen.is_empty() && args.zenoh_config.is_none() {
            // Only connecting: listen nowhere. Zenoh's peer default is
            // port 0 on every interface, which gossip then tells the other
            // peers, who connect back over a non-loopback address.
            set(&mut config, "listen/endpoints", "[]")?;
        }
    }
    if !args.listen.is_empty() || !args.connect.is_empty() {
        set(&mut config, "scouting/multicast/enabled", "false")?;
    }
    if args.lockstep {
        set(&mut config, "transport/unicast/lowlatency", "true")?;
        set(&mut config, "transport/unicast/qos/enabled", "false")?;
    }
    Ok(config)
}

/// Why a session without authentication is open to other machines, or None
/// when it authenticates its peers (TLS with mutual authentication on every
/// link, or user/password) or talks on loopback only.
pub fn exposure(config: &zenoh::Config) -> Option<String> {
    let get = |key: &str| config.get_json(key).unwrap_or_default();
    let endpoints = |key: &str| -> Vec<String> {
        let v: serde_json::Value = serde_json::from_str(&get(key)).unwrap_or_default();
        let list = if v.is_object() { v["peer"].clone() } else { v };
        list.as_array()
            .map(|a| a.iter().filter_map(|e| e.as_str().map(str::to_string)).collect())
            .unwrap_or_default()
    };
    let all: Vec<String> =
        endpoints("listen/endpoints").into_iter().chain(endpoints("connect/endpoints")).collect();
    let only_tls: Vec<String> =
        serde_json::from_str(&get("transport/link/protocols")).unwrap_or_default();
    let mutual_tls = get("transport/link/tls/enable_mtls") == "true"
        && (only_tls == ["tls"] || all.iter().all(|e| e.starts_with("tls/")));
    let usrpwd = get("transport/auth/usrpwd/user") != "null"
        || get("transport/auth/usrpwd/dictionary_file") != "null";
    if mutual_tls || usrpwd {
        return None;
    }
    if get("scouting/multicast/enabled") != "false" {
        return Some("multicast scouting is on (peers on every network are found)".into());
    }
    all.iter().find(|e| !is_loopback(e)).map(|e| format!("endpoint {e} is not on loopback"))
}

/// `tcp/127.0.0.1:7447`, `udp/[::1]:7447`, `tcp/localhost:7447` (metadata
/// after `?` or `#` ignored).
fn is_loopback(endpoint: &str) -> bool {
    let locator = endpoint.split(['?', '#']).next().unwrap_or_default();
    let address = locator.split_once('/').map_or(locator, |(_, a)| a);
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

fn set(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), LinkError> {
    config.insert_json5(key, value).map_err(|e| LinkError::Config {
        key: key.to_string(),
        reason: without_source_locations(&e.to_string()),
    })
}

/// An endpoint flag's shape, before Zenoh sees it: `<protocol>/<address>`,
/// and for the IP protocols a `host:port` with a port that exists (Zenoh's
/// own error names its source files, and takes port 99999 until it fails to
/// connect).
fn check_endpoint(endpoint: &str) -> Result<(), &'static str> {
    let expected = "expected <protocol>/<address>, e.g. tcp/127.0.0.1:7447";
    let Some((protocol, rest)) = endpoint.split_once('/') else { return Err(expected) };
    let address = rest.split(['?', '#']).next().unwrap_or_default();
    if protocol.is_empty() || address.is_empty() {
        return Err(expected);
    }
    if ["tcp", "udp", "tls", "quic"].contains(&protocol) {
        let port =
            address.rsplit_once(':').map(|(host, port)| (host.is_empty(), port.parse::<u16>()));
        match port {
            Some((false, Ok(_))) => {}
            _ => {
                return Err(
                    "expected <host>:<port> with a port in 0..=65535, e.g. tcp/127.0.0.1:7447",
                )
            }
        }
    }
    Ok(())
}

/// Zenoh's error text without the " at <file>.rs:<line>." of its sources.
fn without_source_locations(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find(" at /") {
        out.push_str(&rest[..i]);
        let tail = &rest[i + 4..];
        // skip the path up to ".rs:<digits>"
        match tail.find(".rs:") {
            Some(j) => {
                let after = &tail[j + 4..];
                let digits = after.chars().take_while(|c| c.is_ascii_digit()).count();
                // and the full stop that ends the location
                rest = after[digits..].strip_prefix('.').unwrap_or(&after[digits..]);
            }
            None => {
                out.push_str(" at ");
                rest = tail;
            }
        }
    }
    out.push_str(rest);
    out
}

/// What a decode error is counted under: the key, the kind, and the
/// `Message.field` it names (if any).
type DecodeReason = (String, &'static str, Option<(&'static str, &'static str)>);

/// Decode errors seen on this session, by key, kind and field.
#[derive(Default)]
pub struct DecodeStats {
    counts: Mutex<HashMap<DecodeReason, u64>>,
}

impl DecodeStats {
    fn record(&self, key: &str, err: &DecodeError) {
        let mut counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        let n = counts.entry((key.to_string(), err.kind(), err.field())).or_insert(0);
        *n += 1;
        if *n == 1 {
            tracing::warn!(%key, error = %err, "dropping a payload that does not decode (logged once per key, kind and field)");
        }
    }
    /// The counts by reason, `"<key> <kind>"` or `"<key> <kind>
    /// <Message>.<field>"`, in order.
    pub fn by_reason(&self) -> std::collections::BTreeMap<String, u64> {
        let counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        counts
            .iter()
            .map(|((key, kind, field), n)| {
                let reason = match field {
                    Some((message, field)) => format!("{key} {kind} {message}.{field}"),
                    None => format!("{key} {kind}"),
                };
                (reason, *n)
            })
            .collect()
    }
    /// Total decode errors on every key.
    pub fn total(&self) -> u64 {
        self.counts.lock().unwrap_or_else(|p| p.into_inner()).values().sum()
    }
    /// Decode errors on one key.
    pub fn on_key(&self, key: &str) -> u64 {
        let counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        counts.iter().filter(|((k, _, _), _)| k == key).map(|(_, n)| n).sum()
    }
}

/// An open Zenoh session bound to one vehicle's keys.
pub struct Link {
    session: zenoh::Session,
    keys: Keys,
    stats: Arc<DecodeStats>,
    lossless: bool,
    faults: Option<Arc<FaultyDelivery>>,
}

/// A declared subscriber; dropping it undeclares.
pub struct Subscription {
    _inner: zenoh::pubsub::Subscriber<()>,
}

/// A declared queryable; dropping it undeclares.
pub struct Service {
    _inner: zenoh::query::Queryable<()>,
}

/// A liveliness token; dropping it tells the peers this process is gone.
pub struct Alive {
    _token: zenoh::liveliness::LivelinessToken,
}

/// A typed publisher.
pub struct Publisher<M> {
    inner: zenoh::pubsub::Publisher<'static>,
    _m: PhantomData<fn(&M)>,
}

impl<M: Message> Publisher<M> {
    pub fn put(&self, m: &M) -> Result<(), LinkError> {
        self.inner.put(msg::encode(m)).wait().map_err(zerr)
    }
    /// Put an already-encoded payload (see [`msg::encode`]).
    pub fn put_encoded(&self, bytes: Vec<u8>) -> Result<(), LinkError> {
        self.inner.put(bytes).wait().map_err(zerr)
    }
}

impl Link {
    pub fn open(args: &LinkArgs) -> Result<Link, LinkError> {
        let keys = Keys::new(&args.vehicle_id)?;
        let config = config(args)?;
        if let Some(why) = exposure(&config) {
            static WARNED: std::sync::Once = std::sync::Once::new();
            WARNED.call_once(|| {
                tracing::warn!(
                    "{why} without authentication: any peer that reaches it can command or \
                     impersonate a vehicle. Fly with the secure profile (README, \
                     `rrtqx-ground keys init`) off loopback"
                )
            });
        }
        if args.link_faults.is_some() && args.lockstep {
            return Err(LinkError::Config {
                key: "--link-faults".into(),
                reason: "not with --lockstep: a lost message would stall the lockstep".into(),
            });
        }
        let faults = args.link_faults.map(|f| {
            tracing::warn!(?f, "link faults injected on what this process receives (tests only)");
            FaultyDelivery::start(f)
        });
        let session = zenoh::open(config).wait().map_err(zerr)?;
        let stats = Arc::new(DecodeStats::default());
        Ok(Link { session, keys, stats, lossless: args.lossless, faults })
    }

    pub fn keys(&self) -> &Keys {
        &self.keys
    }
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
    pub fn decode_stats(&self) -> &DecodeStats {
        &self.stats
    }

    pub fn publisher<M: Message>(&self, key: &str, qos: Qos) -> Result<Publisher<M>, LinkError> {
        let inner = self
            .session
            .declare_publisher(key.to_string())
            .priority(qos.priority())
            .congestion_control(if self.lossless {
                CongestionControl::Block
            } else {
                qos.congestion()
            })
            .express(matches!(qos, Qos::Control | Qos::VehicleCommand))
            .wait()
            .map_err(zerr)?;
        Ok(Publisher { inner, _m: PhantomData })
    }

    /// Call `on_message` with every payload on `key` that decodes as an `M`.
    pub fn subscribe<M, F>(&self, key: &str, on_message: F) -> Result<Subscription, LinkError>
    where
        M: Message + 'static,
        F: Fn(M) + Send + Sync + 'static,
    {
        let stats = self.stats.clone();
        let k = key.to_string();
        let deliver = move |bytes: &[u8]| match msg::decode::<M>(bytes) {
            Ok(m) => on_message(m),
            Err(e) => stats.record(&k, &e),
        };
        let builder = self.session.declare_subscriber(key.to_string());
        let inner = match &self.faults {
            None => builder.callback(move |sample| deliver(&sample.payload().to_bytes())).wait(),
            Some(faults) => {
                let (faults, deliver): (_, crate::link_faults::Sink) =
                    (faults.clone(), Arc::new(deliver));
                builder
                    .callback(move |sample| {
                        faults.deliver(sample.payload().to_bytes().into_owned(), deliver.clone())
                    })
                    .wait()
            }
        }
        .map_err(zerr)?;
        Ok(Subscription { _inner: inner })
    }

    /// Every sample on `key_expr` (wildcards allowed) as (key, payload
    /// bytes), undecoded: traffic accounting.
    pub fn subscribe_raw<F>(&self, key_expr: &str, on_sample: F) -> Result<Subscription, LinkError>
    where
        F: Fn(&str, &[u8]) + Send + Sync + 'static,
    {
        let inner = self
            .session
            .declare_subscriber(key_expr.to_string())
            .callback(move |sample| {
                on_sample(sample.key_expr().as_str(), &sample.payload().to_bytes())
            })
            .wait()
            .map_err(zerr)?;
        Ok(Subscription { _inner: inner })
    }

    /// Serve `key`: each query's payload is decoded as a `Req` and answered
    /// with `handler`'s `Rep`. A request that does not decode is counted and
    /// answered with `on_bad(error)` so the asker learns why.
    pub fn serve<Req, Rep, F, B>(
        &self,
        key: &str,
        handler: F,
        on_bad: B,
    ) -> Result<Service, LinkError>
    where
        Req: Message + 'static,
        Rep: Message + 'static,
        F: Fn(Req) -> Rep + Send + Sync + 'static,
        B: Fn(&DecodeError) -> Rep + Send + Sync + 'static,
    {
        let stats = self.stats.clone();
        let k = key.to_string();
        let inner = self
            .session
            .declare_queryable(key.to_string())
            .callback(move |query| {
                let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let reply = match msg::decode::<Req>(&bytes) {
                    Ok(req) => handler(req),
                    Err(e) => {
                        stats.record(&k, &e);
                        on_bad(&e)
                    }
                };
                if let Err(e) = query.reply(query.key_expr().clone(), msg::encode(&reply)).wait() {
                    tracing::warn!(key = %k, error = %e, "could not send a reply");
                }
            })
            .wait()
            .map_err(zerr)?;
        Ok(Service { _inner: inner })
    }

    /// Ask `key` and wait up to `timeout` for the first reply.
    pub fn query<Req: Message, Rep: Message>(
        &self,
        key: &str,
        req: &Req,
        timeout: Duration,
    ) -> Result<Rep, LinkError> {
        let replies = self
            .session
            .get(key.to_string())
            .payload(msg::encode(req))
            .timeout(timeout)
            .wait()
            .map_err(zerr)?;
        let no_reply =
            || LinkError::NoReply { key: key.to_string(), timeout_ms: timeout.as_millis() as u64 };
        // The handler closes when the timeout elapses or every replier answered.
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.into_result() {
                return msg::decode::<Rep>(&sample.payload().to_bytes())
                    .map_err(|source| LinkError::BadReply { key: key.to_string(), source });
            }
        }
        Err(no_reply())
    }

    /// How many peers this session is connected to right now. Connections
    /// to endpoints that were not listening yet at [`Link::open`] are
    /// retried in the background (after 0.1 s, then at most 1 s apart), so
    /// a process that must hear every peer from the start waits on this.
    pub fn connected_peers(&self) -> usize {
        self.session.info().peers_zid().wait().count()
    }

    /// Declare this process alive as `role` for this vehicle.
    pub fn declare_alive(&self, role: Role) -> Result<Alive, LinkError> {
        let token =
            self.session.liveliness().declare_token(self.keys.alive(role)).wait().map_err(zerr)?;
        Ok(Alive { _token: token })
    }

    /// Call `on_change(alive)` whenever a process of `role` appears or goes
    /// (also for those alive before this call).
    pub fn watch_alive<F>(&self, role: Role, on_change: F) -> Result<Subscription, LinkError>
    where
        F: Fn(bool) + Send + Sync + 'static,
    {
        let inner = self
            .session
            .liveliness()
            .declare_subscriber(self.keys.alive(role))
            .history(true)
            .callback(move |sample| on_change(sample.kind() == zenoh::sample::SampleKind::Put))
            .wait()
            .map_err(zerr)?;
        Ok(Subscription { _inner: inner })
    }

    /// Close the session (flushes pending messages).
    pub fn close(self) -> Result<(), LinkError> {
        self.session.close().wait().map_err(zerr)
    }
}

/// Loopback endpoint for a TCP port: `tcp/127.0.0.1:PORT`.
pub fn loopback(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Duration helper for CLI timeouts.
pub fn millis(ms: u64) -> Duration {
    Duration::from_millis(ms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_endpoints_are_refused_with_the_form_expected() {
        for bad in ["garbage", "tcp/", "tcp/127.0.0.1", "tcp/127.0.0.1:99999", "/127.0.0.1:7447"] {
            let a = LinkArgs { connect: vec![bad.into()], ..LinkArgs::default() };
            let e = config(&a).unwrap_err();
            assert!(e.is_bad_input(), "{bad}: {e}");
            let text = e.to_string();
            assert!(text.contains(bad) && text.contains("e.g. tcp/127.0.0.1:7447"), "{text}");
        }
        for good in
            ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tls/localhost:7447", "udp/127.0.0.1:0"]
        {
            let a = LinkArgs { listen: vec![good.into()], ..LinkArgs::default() };
            assert!(config(&a).is_ok(), "{good}");
        }
    }

    #[test]
    fn zenoh_s_source_locations_are_left_out() {
        let text = "Endpoints must be of the form x: garbage at /root/.cargo/registry/src/zenoh-protocol-1.10.2/src/core/endpoint.rs:615. at /root/x/config.rs:86.";
        assert_eq!(without_source_locations(text), "Endpoints must be of the form x: garbage");
    }

    #[test]
    fn explicit_endpoints_turn_multicast_off() {
        let args = LinkArgs {
            listen: vec![loopback(17447)],
            connect: vec![loopback(17448)],
            vehicle_id: "uav1".into(),
            ..Default::default()
        };
        let c = config(&args).unwrap();
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert!(c.get_json("listen/endpoints").unwrap().contains("127.0.0.1:17447"));
        assert!(c.get_json("connect/endpoints").unwrap().contains("127.0.0.1:17448"));
    }

    #[test]
    fn a_session_that_only_connects_listens_nowhere() {
        let args = LinkArgs {
            connect: vec![loopback(17448)],
            vehicle_id: "uav1".into(),
            ..Default::default()
        };
        let c = config(&args).unwrap();
        assert_eq!(c.get_json("listen/endpoints").unwrap(), "[]");
        assert!(c.get_json("connect/retry").unwrap().contains("\"period_init_ms\":100"));
    }

    #[test]
    fn only_unauthenticated_sessions_off_loopback_are_exposed() {
        let with = |listen: &[&str], file: Option<&str>| {
            let mut c = config(&LinkArgs {
                listen: listen.iter().map(|s| s.to_string()).collect(),
                vehicle_id: "uav1".into(),
                ..Default::default()
            })
            .unwrap();
            if let Some(auth) = file {
                c.insert_json5("transport/auth/usrpwd", auth).unwrap();
            }
            exposure(&c)
        };
        assert_eq!(with(&["tcp/127.0.0.1:7447", "tcp/[::1]:7448"], None), None);
        assert_eq!(with(&["tcp/localhost:7447"], None), None);
        assert!(with(&["tcp/0.0.0.0:7447"], None).unwrap().contains("0.0.0.0"));
        assert!(with(&["tcp/192.168.1.20:7447#iface=wlan0"], None).is_some());
        // Zenoh's default: multicast scouting, every interface.
        assert!(with(&[], None).unwrap().contains("multicast"));
        let usrpwd = r#"{user: "air", password: "x"}"#;
        assert_eq!(with(&["tcp/0.0.0.0:7447"], Some(usrpwd)), None);
        let mut tls = config(&LinkArgs {
            listen: vec!["tls/0.0.0.0:7447".into()],
            vehicle_id: "uav1".into(),
            ..Default::default()
        })
        .unwrap();
        assert!(exposure(&tls).is_some(), "TLS without client authentication names no peer");
        tls.insert_json5("transport/link/tls/enable_mtls", "true").unwrap();
        assert_eq!(exposure(&tls), None);
    }

    #[test]
    fn bad_config_file_names_the_file() {
        let args = LinkArgs {
            zenoh_config: Some("/nonexistent/zenoh.json5".into()),
            vehicle_id: "uav1".into(),
            ..Default::default()
        };
        let e = config(&args).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/zenoh.json5"), "{e}");
    }
}
