//! Reading what a recording holds for a replay: the setup, every frame's region and images,
//! and every arm's cycle records, checked for completeness.

use super::records::{CycleRecord, FRAME_TOPIC, FrameInfo, SETUP_TOPIC, SetupRecord, cycle_topic};
use foxglove::Decode;
use foxglove::schemas::CompressedImage;
use image::DynamicImage;
use std::collections::BTreeMap;
use std::path::Path;

pub use crate::error::ReplayError;

/// One recorded frame.
#[derive(Clone, Debug)]
pub struct RecordedFrame {
    /// Stamp, sequence and regions.
    pub info: FrameInfo,
    /// Left and right images of the regions (grey, or colour), when recorded.
    pub images: Option<(DynamicImage, DynamicImage)>,
}

/// Everything a replay needs from a recording.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The setup.
    pub setup: SetupRecord,
    /// Every frame, in stamp order.
    pub frames: Vec<RecordedFrame>,
    /// Per arm (the setup's order), its cycle records by stamp.
    pub cycles: Vec<BTreeMap<u64, CycleRecord>>,
}

/// Read `path`.
pub fn read_recording(path: &Path) -> Result<Recorded, ReplayError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ReplayError::Io {
        path: name.clone(),
        source,
    })?;
    read_recording_bytes(&bytes, &name)
}

/// A recording's bytes; `name` names it in errors.
pub fn read_recording_bytes(bytes: &[u8], name: &str) -> Result<Recorded, ReplayError> {
    let name = name.to_string();
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReplayError::NotMcap(
            name,
            "no MCAP magic at its start".into(),
        ));
    }
    let stream = mcap::MessageStream::new(bytes).map_err(|e| match e {
        mcap::McapError::BadMagic => ReplayError::NotMcap(name.clone(), e.to_string()),
        other => ReplayError::Truncated(name.clone(), other.to_string()),
    })?;
    let bad = |topic: &str, stamp_ns: u64, message: String| ReplayError::BadRecord {
        path: name.clone(),
        topic: topic.to_string(),
        stamp_ns,
        message,
    };
    let mut setup: Option<SetupRecord> = None;
    let mut infos: BTreeMap<u64, FrameInfo> = BTreeMap::new();
    let mut images: [BTreeMap<u64, DynamicImage>; 2] = Default::default();
    let mut by_topic: BTreeMap<String, BTreeMap<u64, CycleRecord>> = BTreeMap::new();
    for message in stream {
        let m = message.map_err(|e| match e {
            mcap::McapError::BadMagic => ReplayError::NotMcap(name.clone(), e.to_string()),
            other => ReplayError::Truncated(name.clone(), other.to_string()),
        })?;
        let topic = m.channel.topic.as_str();
        let ns = m.log_time;
        let json = |what: &str| -> Result<serde_json::Value, ReplayError> {
            serde_json::from_slice(&m.data).map_err(|e| bad(topic, ns, format!("{what}: {e}")))
        };
        match topic {
            SETUP_TOPIC => {
                setup = Some(
                    serde_json::from_value(json("setup")?)
                        .map_err(|e| bad(topic, ns, e.to_string()))?,
                )
            }
            FRAME_TOPIC => {
                let info: FrameInfo = serde_json::from_value(json("frame")?)
                    .map_err(|e| bad(topic, ns, e.to_string()))?;
                infos.insert(info.stamp_ns, info);
            }
            "/ll/region" | "/rl/region" => {
                let lens = usize::from(topic == "/rl/region");
                let msg = CompressedImage::decode(&m.data[..])
                    .map_err(|e| bad(topic, ns, e.to_string()))?;
                let img = image::load_from_memory(&msg.data)
                    .map_err(|e| bad(topic, ns, format!("image: {e}")))?;
                images[lens].insert(ns, img);
            }
            t if t.ends_with("/control/cycle") => {
                let record: CycleRecord = serde_json::from_value(json("cycle")?)
                    .map_err(|e| bad(topic, ns, e.to_string()))?;
                by_topic
                    .entry(t.to_string())
                    .or_default()
                    .insert(record.stamp_ns, record);
            }
            _ => {}
        }
    }
    let setup = setup.ok_or_else(|| ReplayError::NoSetup(name.clone()))?;
    if images[0].is_empty() || images[1].is_empty() {
        return Err(ReplayError::NoImages(name));
    }
    let [mut left, mut right] = images;
    let frames = infos
        .into_values()
        .map(|info| {
            let pair = match (left.remove(&info.stamp_ns), right.remove(&info.stamp_ns)) {
                (Some(l), Some(r)) if info.regions_recorded => Some((l, r)),
                _ => None,
            };
            RecordedFrame { info, images: pair }
        })
        .collect();
    let cycles = setup
        .arms
        .iter()
        .map(|a| by_topic.remove(&cycle_topic(&a.name)).unwrap_or_default())
        .collect();
    Ok(Recorded {
        setup,
        frames,
        cycles,
    })
}
