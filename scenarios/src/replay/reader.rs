//! Reading what a recording holds for a replay: the setup, every frame's region and images,
//! and every arm's cycle records, checked for completeness.

use crate::recording::records::{
    CycleRecord, FRAME_TOPIC, FrameInfo, SETUP_TOPIC, SetupRecord, cycle_topic,
};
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

/// Every top-level record's length fits in the bytes after it. The mcap crate (0.26) adds
/// a record's claimed length to its header size unchecked, so a forged length near 2⁶⁴
/// overflows inside it (found by the `recording` fuzz target); this walk refuses such a file
/// first. Records are an opcode byte and a little-endian u64 length, after the 8-byte magic;
/// the walk stops at the footer (opcode 0x02), whose end magic follows.
fn check_record_lengths(bytes: &[u8]) -> Result<(), String> {
    const MAGIC_LEN: usize = 8;
    const FOOTER: u8 = 0x02;
    let mut at = MAGIC_LEN;
    while at < bytes.len() {
        let Some(header) = bytes.get(at..at + 9) else {
            // A cut-off record header: the reader reports the truncation itself.
            return Ok(());
        };
        let opcode = header[0];
        let len = u64::from_le_bytes(header[1..9].try_into().expect("eight bytes"));
        let left = (bytes.len() - at - 9) as u64;
        if len > left {
            return Err(format!(
                "record 0x{opcode:02x} at byte {at} claims {len} bytes, the file has {left} after it"
            ));
        }
        if opcode == FOOTER {
            return Ok(());
        }
        let body = &bytes[at + 9..at + 9 + len as usize];
        if opcode == ATTACHMENT && !attachment_fits(body) {
            return Err(format!(
                "attachment record at byte {at} is shorter ({len} bytes) than its own header"
            ));
        }
        if opcode == CHUNK {
            check_uncompressed_chunk(body).map_err(|why| format!("chunk at byte {at}: {why}"))?;
        }
        at += 9 + len as usize;
    }
    Ok(())
}

/// Attachment records' opcode.
const ATTACHMENT: u8 = 0x09;
/// Chunk records' opcode.
const CHUNK: u8 = 0x06;

/// The u32-prefixed string at `at` of `body`: where it ends.
fn string_end(body: &[u8], at: usize) -> Option<usize> {
    let n = u32::from_le_bytes(body.get(at..at.checked_add(4)?)?.try_into().ok()?) as usize;
    at.checked_add(4)?.checked_add(n)
}

/// An uncompressed chunk's records each fit in the chunk: the mcap crate (0.26) subtracts an
/// inner record's length from what is left of the chunk unchecked (found by the `recording`
/// fuzz target). A chunk is two u64 times, the u64 uncompressed size, a u32 CRC, the
/// compression (a u32-prefixed string, empty for none), the u64 size of the records, and the
/// records. Compressed chunks are left to the crate, which checks what it decompresses.
fn check_uncompressed_chunk(body: &[u8]) -> Result<(), String> {
    const COMPRESSION_AT: usize = 28;
    let Some(compression_end) = string_end(body, COMPRESSION_AT) else {
        return Err("shorter than its own header".into());
    };
    if compression_end != COMPRESSION_AT + 4 {
        return Ok(());
    }
    let Some(size) = body.get(compression_end..compression_end + 8) else {
        return Err("shorter than its own header".into());
    };
    let size = u64::from_le_bytes(size.try_into().expect("eight bytes"));
    let records = &body[compression_end + 8..];
    if size > records.len() as u64 {
        return Err(format!(
            "claims {size} bytes of records, holds {}",
            records.len()
        ));
    }
    let records = &records[..size as usize];
    let mut at = 0;
    while at < records.len() {
        let Some(header) = records.get(at..at + 9) else {
            return Err(format!(
                "a record header cut off at byte {at} of its records"
            ));
        };
        let len = u64::from_le_bytes(header[1..9].try_into().expect("eight bytes"));
        let left = (records.len() - at - 9) as u64;
        if len > left {
            return Err(format!(
                "record 0x{:02x} at byte {at} of its records claims {len} bytes, {left} are left",
                header[0]
            ));
        }
        at += 9 + len as usize;
    }
    Ok(())
}

/// Whether an attachment record's body holds its header (two u64 times, two u32-prefixed
/// strings, the u64 data length) and its u32 CRC: the mcap crate (0.26) slices
/// `body[header..len − 4]` unchecked, which panics on a shorter body (found by the
/// `recording` fuzz target).
fn attachment_fits(body: &[u8]) -> bool {
    let header = string_end(body, 16)
        .and_then(|at| string_end(body, at))
        .and_then(|at| at.checked_add(8));
    header
        .and_then(|h| h.checked_add(4))
        .is_some_and(|need| need <= body.len())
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
    check_record_lengths(bytes).map_err(|why| ReplayError::Truncated(name.clone(), why))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_claiming_more_bytes_than_the_file_has_is_refused_before_the_mcap_reader() {
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.push(0x01); // a header record …
        bytes.extend_from_slice(&u64::MAX.to_le_bytes()); // … of 2⁶⁴ − 1 bytes
        bytes.extend_from_slice(&[0; 32]);
        let err = read_recording_bytes(&bytes, "forged.mcap").unwrap_err();
        assert!(matches!(err, ReplayError::Truncated(..)), "{err}");
        assert!(err.to_string().contains("claims"), "{err}");
        // The fuzzer's own find, kept as a regression input.
        let found = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fuzz/regressions/recording/record-length-overflows-mcap-reader"
        ))
        .unwrap();
        assert!(read_recording_bytes(&found, "found.mcap").is_err());
    }

    #[test]
    fn an_attachment_shorter_than_its_header_is_refused_before_the_mcap_reader() {
        let attachment = |body: &[u8]| {
            let mut bytes = mcap::MAGIC.to_vec();
            bytes.push(ATTACHMENT);
            bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
            bytes.extend_from_slice(body);
            bytes
        };
        // Times, an empty name and media type, a zero data length: 36 bytes, and the CRC.
        let mut whole = vec![0u8; 16];
        whole.extend_from_slice(&0u32.to_le_bytes());
        whole.extend_from_slice(&0u32.to_le_bytes());
        whole.extend_from_slice(&0u64.to_le_bytes());
        assert!(!attachment_fits(&whole));
        whole.extend_from_slice(&0u32.to_le_bytes());
        assert!(attachment_fits(&whole));
        // A name claiming 2³² − 1 bytes.
        let mut long_name = vec![0u8; 16];
        long_name.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(!attachment_fits(&long_name));
        let err = read_recording_bytes(&attachment(&whole[..31]), "short.mcap").unwrap_err();
        assert!(err.to_string().contains("attachment"), "{err}");
        // The fuzzer's find, kept as a regression input.
        let found = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fuzz/regressions/recording/attachment-shorter-than-its-header"
        ))
        .unwrap();
        let err = read_recording_bytes(&found, "found.mcap").unwrap_err();
        assert!(err.to_string().contains("attachment"), "{err}");
    }

    #[test]
    fn an_uncompressed_chunk_whose_record_overruns_it_is_refused_before_the_mcap_reader() {
        let chunk = |inner_len: u64| {
            let mut records = vec![0x05u8];
            records.extend_from_slice(&inner_len.to_le_bytes());
            records.extend_from_slice(&[0; 4]);
            let mut body = vec![0u8; 28];
            body.extend_from_slice(&0u32.to_le_bytes()); // no compression
            body.extend_from_slice(&(records.len() as u64).to_le_bytes());
            body.extend_from_slice(&records);
            body
        };
        assert_eq!(check_uncompressed_chunk(&chunk(4)), Ok(()));
        let err = check_uncompressed_chunk(&chunk(5)).unwrap_err();
        assert!(err.contains("claims 5 bytes, 4 are left"), "{err}");
        assert!(check_uncompressed_chunk(&chunk(u64::MAX)).is_err());
        assert!(check_uncompressed_chunk(&[0; 20]).is_err());
        // The fuzzer's find, kept as a regression input.
        let found = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fuzz/regressions/recording/chunk-record-overruns-its-chunk"
        ))
        .unwrap();
        let err = read_recording_bytes(&found, "found.mcap").unwrap_err();
        assert!(err.to_string().contains("chunk"), "{err}");
    }
}
