//! Names on the wire, as rmw_zenoh (ROS 2 Jazzy/Kilted, `rmw_zenoh_cpp` ≥ 0.6) makes them, so
//! that a ROS 2 node on `rmw_zenoh_cpp` finds hil's topics and reads them:
//!
//! - data: `<domain>/<topic without its leading '/'>/<DDS type name>/<RIHS01 hash>`, e.g.
//!   `0/PSM1/measured_js/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e…`;
//! - discovery: a liveliness token per node and per publisher and subscription,
//!   `@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP|MS>/<enclave>/<namespace>/<node>` (and for a
//!   topic `/<topic>/<type>/<hash>/<qos>`), every `/` inside a name replaced by `%`;
//! - every sample carries a 33-byte attachment: sequence number (i64 LE, from 1), source
//!   time stamp (i64 LE, ns since the UNIX epoch), then the publisher's GID as a sequence
//!   (LEB128 length `0x10`, 16 bytes); the GID is XXH3-128 of the publisher's liveliness token,
//!   low 64 bits then high, little-endian.

use crate::msgs::{RosMessage, dds_type_name};

/// The QoS chunk of a token for reliable, volatile, keep-last 10 (every other policy at
/// rmw_zenoh's default, which the format leaves empty).
pub const QOS_RELIABLE_KEEP_LAST_10: &str = "::,10:,:,:,,";

/// One topic: its full ROS name and its type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// Fully qualified ROS name (`/PSM1/measured_js`).
    pub name: String,
    /// ROS type (`sensor_msgs/msg/JointState`).
    pub ros_type: &'static str,
    /// Its RIHS01 hash.
    pub hash: &'static str,
}

impl Topic {
    /// Topic `name` of message type `M`.
    pub fn of<M: RosMessage>(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            ros_type: M::TYPE,
            hash: M::HASH,
        }
    }

    /// The key expression its samples are put on.
    pub fn key_expr(&self, domain: u32) -> String {
        let name = self.name.strip_prefix('/').unwrap_or(&self.name);
        let name = name.strip_suffix('/').unwrap_or(name);
        format!(
            "{domain}/{name}/{}/{}",
            dds_type_name(self.ros_type),
            self.hash
        )
    }
}

/// A ROS node: the process's entity that owns the topics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeName {
    /// Its namespace (`/` or `/PSM1`).
    pub namespace: String,
    /// Its name.
    pub name: String,
}

/// What an entity is, as its token says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntityKind {
    /// `NN`.
    Node,
    /// `MP`.
    Publisher,
    /// `MS`.
    Subscription,
}

impl EntityKind {
    fn tag(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscription => "MS",
        }
    }
}

/// `/` → `%`, as rmw_zenoh mangles names inside tokens.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// Where an entity lives: session, node, its own id (rmw_zenoh's context-wide counter).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EntityId {
    /// The Zenoh session id as it prints (lowercase hex).
    pub zid: String,
    /// The node's id.
    pub nid: u64,
    /// This entity's id (the node's own for its `NN` token).
    pub id: u64,
}

/// A liveliness token: the node's (`topic` `None`) or one of its publishers' or
/// subscriptions'.
pub fn liveliness_token(
    domain: u32,
    entity: &EntityId,
    kind: EntityKind,
    node: &NodeName,
    topic: Option<(&Topic, &str)>,
) -> String {
    let mut token = format!(
        "@ros2_lv/{domain}/{}/{}/{}/{}/%/{}/{}",
        entity.zid,
        entity.nid,
        entity.id,
        kind.tag(),
        mangle(&node.namespace),
        mangle(&node.name)
    );
    if let Some((topic, qos)) = topic {
        token.push_str(&format!(
            "/{}/{}/{}/{qos}",
            mangle(&topic.name),
            mangle(&dds_type_name(topic.ros_type)),
            mangle(topic.hash)
        ));
    }
    token
}

/// The GID rmw_zenoh derives from an entity's token.
pub fn gid_of(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut gid = [0; 16];
    gid[..8].copy_from_slice(&(h as u64).to_le_bytes());
    gid[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    gid
}

/// The attachment of one sample.
pub fn attachment(sequence: i64, source_time_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0; 33];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&source_time_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

/// The sequence number, source time and GID of an attachment; `None` when it is not one.
pub fn parse_attachment(a: &[u8]) -> Option<(i64, i64, [u8; 16])> {
    if a.len() != 33 || a[16] != 16 {
        return None;
    }
    Some((
        i64::from_le_bytes(a[..8].try_into().ok()?),
        i64::from_le_bytes(a[8..16].try_into().ok()?),
        a[17..].try_into().ok()?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::JointState;

    /// A String message type for the design document's example.
    struct StdString;
    impl RosMessage for StdString {
        const TYPE: &'static str = "std_msgs/msg/String";
        const HASH: &'static str =
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
        fn write(&self, _: &mut crate::cdr::CdrWriter) {}
        fn read(_: &mut crate::cdr::CdrReader<'_>) -> Result<Self, crate::cdr::CdrError> {
            Ok(Self)
        }
    }

    #[test]
    fn keys_are_those_of_rmw_zenohs_design_document() {
        // rmw_zenoh docs/design.md, "Topic and Service name mapping to Zenoh key expressions".
        assert_eq!(
            Topic::of::<StdString>("/chatter").key_expr(0),
            "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            Topic::of::<JointState>("/PSM1/measured_js").key_expr(0),
            "0/PSM1/measured_js/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
        );
        // design.md, "Graph Cache": the talker's publisher token (keep-last 7).
        let talker = NodeName {
            namespace: "/".into(),
            name: "talker".into(),
        };
        let entity = EntityId {
            zid: "8b20917502ee955ac4476e0266340d5c".into(),
            nid: 0,
            id: 10,
        };
        let topic = Topic::of::<StdString>("/chatter");
        assert_eq!(
            liveliness_token(
                0,
                &entity,
                EntityKind::Publisher,
                &talker,
                Some((&topic, "::,7:,:,:,,"))
            ),
            "@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
        );
        let listener = NodeName {
            namespace: "/".into(),
            name: "listener".into(),
        };
        let node = EntityId {
            zid: "aac3178e146ba6f1fc6e6a4085e77f21".into(),
            nid: 0,
            id: 0,
        };
        assert_eq!(
            liveliness_token(0, &node, EntityKind::Node, &listener, None),
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
        );
    }

    #[test]
    fn the_gid_is_xxh3_128_of_the_token_as_python_xxhash_computes_it() {
        // python3 -c "import xxhash; h = xxhash.xxh3_128(token).intdigest(); …" (low, high LE)
        let token = "@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,";
        assert_eq!(
            gid_of(token),
            [
                0xeb, 0x85, 0xfa, 0x88, 0x3b, 0x78, 0x46, 0xdc, 0x44, 0x8a, 0x45, 0x01, 0x89, 0x0a,
                0xd0, 0x62
            ]
        );
    }

    #[test]
    fn attachments_are_33_bytes_and_read_back() {
        let gid = [7; 16];
        let a = attachment(1, 1_700_000_000_000_000_000, &gid);
        assert_eq!(&a[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(a[16], 0x10);
        assert_eq!(
            parse_attachment(&a),
            Some((1, 1_700_000_000_000_000_000, gid))
        );
        assert_eq!(parse_attachment(&a[..32]), None);
    }
}
