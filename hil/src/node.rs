//! A ROS 2 node on Zenoh the way rmw_zenoh makes one: a session, a node liveliness token,
//! publishers that attach rmw_zenoh's 33-byte attachment to every sample and announce
//! themselves with a token, subscriptions that hand each payload to a callback.

use crate::error::HilError;
use crate::keys::{
    self, EntityId, EntityKind, NodeName, QOS_RELIABLE_KEEP_LAST_10, Topic, liveliness_token,
};
use crate::msgs::RosMessage;
use crate::robot_config::{TlsFiles, TransportMode};
use std::marker::PhantomData;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;

/// How a process joins the network: peer mode, multicast scouting off, explicit endpoints
/// (rmw_zenoh's own default session is a peer that connects to a router on
/// `tcp/localhost:7447`; here either side may listen).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoints {
    /// Where to listen (`tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Where to connect.
    pub connect: Vec<String>,
}

/// Zenoh's own log on stderr when `RUST_LOG` asks for it (`RUST_LOG=zenoh=debug`): why a
/// link broke or a TLS handshake was refused. Nothing without `RUST_LOG`.
pub fn log_from_env() {
    zenoh::try_init_log_from_env();
}

/// The link lease (ms): a peer silent this long is gone.
pub const LINK_LEASE_MS: u64 = 400;

/// Open a Zenoh peer session on `endpoints`. A listen endpoint that cannot be bound is an
/// error; a connect endpoint with nobody there is not (the peer keeps trying): callers that
/// need a robot wait for it with their own deadline.
pub fn open_session(endpoints: &Endpoints) -> Result<zenoh::Session, HilError> {
    open_session_as(endpoints, TransportMode::Peer, None)
}

/// Open a Zenoh session on `endpoints` as a peer or as a client of a router (ROS 2's
/// `rmw_zenohd`: a client listens nowhere and reaches everyone through the router it connects
/// to). With `tls`, every endpoint is a `quic/` or `tls/` one and both ends of every link show a
/// certificate signed by the same authority (see [`tls`](crate::tls)).
pub fn open_session_as(
    endpoints: &Endpoints,
    mode: TransportMode,
    tls: Option<&TlsFiles>,
) -> Result<zenoh::Session, HilError> {
    if mode == TransportMode::Client && !endpoints.listen.is_empty() {
        return Err(HilError::Config(
            "a client listens nowhere: it connects to its router".into(),
        ));
    }
    if mode == TransportMode::Client && endpoints.connect.is_empty() {
        return Err(HilError::Config(
            "a client needs its router's endpoint to connect to".into(),
        ));
    }
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| HilError::Config(format!("{key} = {value}: {e}")))
    };
    let list = |v: &[String]| {
        format!(
            "[{}]",
            v.iter()
                .map(|e| format!("\"{e}\""))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    let mode_name = match mode {
        TransportMode::Peer => "\"peer\"",
        TransportMode::Client => "\"client\"",
    };
    set(&mut config, "mode", mode_name.into())?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "listen/endpoints", list(&endpoints.listen))?;
    set(&mut config, "connect/endpoints", list(&endpoints.connect))?;
    // A listener that cannot bind must fail now, not retry in the background.
    set(&mut config, "listen/exit_on_failure", "true".into())?;
    set(&mut config, "connect/exit_on_failure", "false".into())?;
    // Keep knocking at a robot that is not there yet, often: a client started beside its
    // robot finds it within a tenth of a second of the robot coming up.
    set(
        &mut config,
        "connect/retry",
        "{ period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2 }".into(),
    )?;
    // A robot that stops answering at all (frozen, unplugged) must be noticed within half a
    // second: a 400 ms link lease with a keep-alive every 100 ms (Zenoh's own threads send
    // them, so a long render does not starve them). A process that ends closes its link and
    // is noticed at once.
    set(
        &mut config,
        "transport/link/tx/lease",
        LINK_LEASE_MS.to_string(),
    )?;
    set(&mut config, "transport/link/tx/keep_alive", "4".into())?;
    let all: Vec<&String> = endpoints.listen.iter().chain(&endpoints.connect).collect();
    crate::tls::configure(&mut config, tls, &all)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| HilError::Transport(format!("cannot open a session on {endpoints:?}: {e}")))
}

/// A Zenoh router configured as ROS 2's `rmw_zenohd` is by default (its
/// `DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5`: router mode, multicast scouting off, gossip to
/// routers and peers, time-stamping on, no failover brokering between peers), listening on
/// `listen` instead of `tcp/[::]:7447`, with a 60 s link lease. For tests and demos that
/// need the router a rig has; a lab runs `ros2 run rmw_zenoh_cpp rmw_zenohd`. With `tls` it
/// accepts only peers whose certificate its authority signed.
pub fn open_router(listen: &str, tls: Option<&TlsFiles>) -> Result<zenoh::Session, HilError> {
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|e| HilError::Config(format!("{key} = {value}: {e}")))
    };
    set(&mut config, "mode", "\"router\"")?;
    set(&mut config, "listen/endpoints", &format!("[\"{listen}\"]"))?;
    set(&mut config, "listen/exit_on_failure", "true")?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    set(&mut config, "scouting/gossip/enabled", "true")?;
    set(
        &mut config,
        "scouting/gossip/target",
        "{ router: [\"router\", \"peer\"], peer: [\"router\"] }",
    )?;
    set(
        &mut config,
        "timestamping/enabled",
        "{ router: true, peer: true, client: true }",
    )?;
    set(
        &mut config,
        "routing/router/peers_failover_brokering",
        "false",
    )?;
    set(&mut config, "transport/link/tx/lease", "60000")?;
    crate::tls::configure(&mut config, tls, &[&listen.to_string()])?;
    zenoh::open(config)
        .wait()
        .map_err(|e| HilError::Transport(format!("cannot open a router on {listen}: {e}")))
}

fn declare_token(session: &zenoh::Session, token: String) -> Result<LivelinessToken, HilError> {
    session
        .liveliness()
        .declare_token(token.clone())
        .wait()
        .map_err(|e| HilError::Transport(format!("token {token}: {e}")))
}

/// A TCP endpoint on the loopback interface whose port is free now (for tests, examples and
/// benchmarks that start a robot beside its controller).
pub fn free_loopback_endpoint() -> std::io::Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// A ROS node: its session, its token, a counter for its entities' ids.
pub struct RosNode {
    session: zenoh::Session,
    domain: u32,
    name: NodeName,
    zid: String,
    nid: u64,
    next_id: AtomicU64,
    _token: LivelinessToken,
}

impl RosNode {
    /// Node `name` on `session` in ROS domain `domain`.
    pub fn new(session: zenoh::Session, domain: u32, name: NodeName) -> Result<Self, HilError> {
        let zid = session.zid().to_string();
        let entity = EntityId {
            zid: zid.clone(),
            nid: 0,
            id: 0,
        };
        let token = liveliness_token(domain, &entity, EntityKind::Node, &name, None);
        let _token = declare_token(&session, token)?;
        Ok(Self {
            session,
            domain,
            name,
            zid,
            nid: 0,
            next_id: AtomicU64::new(1),
            _token,
        })
    }

    /// The session.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The ROS domain.
    pub fn domain(&self) -> u32 {
        self.domain
    }

    /// The key expression of the node token of node `name` in any session.
    pub fn node_token_pattern(domain: u32, name: &NodeName) -> String {
        format!(
            "@ros2_lv/{domain}/*/*/*/NN/%/{}/{}",
            keys::mangle(&name.namespace),
            keys::mangle(&name.name)
        )
    }

    fn declare_token(&self, token: String) -> Result<LivelinessToken, HilError> {
        declare_token(&self.session, token)
    }

    fn entity_token(&self, kind: EntityKind, topic: &Topic) -> String {
        let entity = EntityId {
            zid: self.zid.clone(),
            nid: self.nid,
            id: self.next_id.fetch_add(1, Ordering::Relaxed),
        };
        liveliness_token(
            self.domain,
            &entity,
            kind,
            &self.name,
            Some((topic, QOS_RELIABLE_KEEP_LAST_10)),
        )
    }

    /// A publisher of `M` on topic `name`: reliable, blocking under congestion (a command or a
    /// frame is never dropped silently on loopback), express (not batched: latency first).
    pub fn publisher<M: RosMessage>(&self, name: &str) -> Result<RosPublisher<M>, HilError> {
        let topic = Topic::of::<M>(name);
        let token = self.entity_token(EntityKind::Publisher, &topic);
        let gid = keys::gid_of(&token);
        let key = topic.key_expr(self.domain);
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| HilError::Transport(format!("publisher {key}: {e}")))?;
        let token = self.declare_token(token)?;
        Ok(RosPublisher {
            publisher,
            gid,
            sequence: AtomicI64::new(1),
            topic: name.to_string(),
            bytes: AtomicU64::new(0),
            _token: token,
            _message: PhantomData,
        })
    }

    /// A subscription to topic `name` of `M`: every sample's payload goes to `on_payload`
    /// (on a Zenoh thread; it must not block).
    pub fn subscribe<M: RosMessage>(
        &self,
        name: &str,
        on_payload: impl Fn(Vec<u8>) + Send + Sync + 'static,
    ) -> Result<RosSubscription, HilError> {
        self.subscribe_with_sender::<M>(name, move |payload, _| on_payload(payload))
    }

    /// The same, with the publisher's GID from the sample's rmw_zenoh attachment (`None`
    /// without one), so that a robot can tell who sent a command.
    pub fn subscribe_with_sender<M: RosMessage>(
        &self,
        name: &str,
        on_payload: impl Fn(Vec<u8>, Option<[u8; 16]>) + Send + Sync + 'static,
    ) -> Result<RosSubscription, HilError> {
        let topic = Topic::of::<M>(name);
        let token = self.entity_token(EntityKind::Subscription, &topic);
        let key = topic.key_expr(self.domain);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let gid = sample
                    .attachment()
                    .and_then(|a| keys::parse_attachment(&a.to_bytes()).map(|(_, _, gid)| gid));
                on_payload(sample.payload().to_bytes().into_owned(), gid)
            })
            .wait()
            .map_err(|e| HilError::Transport(format!("subscriber {key}: {e}")))?;
        let token = self.declare_token(token)?;
        Ok(RosSubscription {
            _subscriber: subscriber,
            _token: token,
        })
    }
}

/// One topic's publisher.
pub struct RosPublisher<M> {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: AtomicI64,
    topic: String,
    bytes: AtomicU64,
    _token: LivelinessToken,
    _message: PhantomData<fn(&M)>,
}

impl<M: RosMessage> RosPublisher<M> {
    /// Put one message, with its attachment.
    pub fn send(&self, message: &M) -> Result<(), HilError> {
        self.send_payload(message.encode())
    }

    /// Put an already encoded payload (tests put malformed ones).
    pub fn send_payload(&self, payload: Vec<u8>) -> Result<(), HilError> {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed);
        self.bytes
            .fetch_add(payload.len() as u64, Ordering::Relaxed);
        let attachment = keys::attachment(sequence, now, &self.gid);
        self.publisher
            .put(payload)
            .attachment(attachment.to_vec())
            .wait()
            .map_err(|e| HilError::Transport(format!("put on {}: {e}", self.topic)))
    }

    /// Payload bytes put so far.
    pub fn bytes_sent(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }
}

/// A subscription; dropping it undeclares it.
pub struct RosSubscription {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _token: LivelinessToken,
}

/// Counts and logs payloads that could not be read: logged with their topic and reason (the
/// first ten of each topic, then every hundredth), dropped, counted.
#[derive(Debug, Default)]
pub struct DropLog {
    dropped: AtomicU64,
}

impl DropLog {
    /// A new log.
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Note one dropped payload.
    pub fn drop_payload(&self, who: &str, topic: &str, why: &dyn std::fmt::Display) {
        let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
        if n <= 10 || n.is_multiple_of(100) {
            eprintln!("{who}: dropped a payload on {topic} ({n} so far): {why}");
        }
    }

    /// Payloads dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
