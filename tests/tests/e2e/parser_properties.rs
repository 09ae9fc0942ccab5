//! Property tests of the file parsers and the transport's decoders, over the shipped files
//! with one number replaced (as a user editing them would) and over arbitrary text: no
//! parser panics, a non-finite number is refused at the line that holds it, and every error
//! names a line of the file.

use ctwin_geometry::camera::parse_rig;
use ctwin_geometry::toml_location::FileError;
use ctwin_hil::msgs::{Header, JointState, RosMessage, Time};
use ctwin_scenarios::plant_file::parse_plant_file;
use ctwin_scenarios::scenario::parse_scenario;
use ctwin_scenarios::scene_file::parse_scene;
use ctwin_sim::rod::spec::parse_rod_spec;
use ctwin_tests::workspace_root;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

type Parser = fn(&str, &Path) -> Result<(), FileError>;

/// A shipped file of each format, with its parser (relative rig paths resolve beside it).
fn shipped() -> Vec<(PathBuf, Parser)> {
    let root = workspace_root();
    let mut files: Vec<(PathBuf, Parser)> = vec![
        (root.join("geometry/rigs/default.toml"), |s, p| {
            parse_rig(s, p).map(drop)
        }),
        (root.join("render/scenes/example.toml"), |s, p| {
            parse_scene(s, p).map(drop)
        }),
        (root.join("examples/rod-quarter-arc.toml"), |s, p| {
            parse_rod_spec(s, p).map(drop)
        }),
        (root.join("fuzz/corpus/plant/identified.toml"), |s, p| {
            parse_plant_file(s, p).map(drop)
        }),
    ];
    for name in [
        "cube-120g-closed.toml",
        "cube-120g-occlusion.toml",
        "two-arm-cube-closed.toml",
        "suture-grape.toml",
        "identify-excitation-100g.toml",
        "cube-120g-campaign.toml",
        "faults-all.toml",
    ] {
        files.push((root.join("scenarios/scenarios").join(name), |s, p| {
            parse_scenario(s, p).map(drop)
        }));
    }
    files
}

/// Byte ranges (and 1-based lines) of the numbers on the right of `key = …` lines, outside
/// strings and comments.
fn numbers(source: &str) -> Vec<(std::ops::Range<usize>, usize)> {
    let mut found = Vec::new();
    let mut offset = 0;
    for (index, line) in source.split_inclusive('\n').enumerate() {
        let code = line.split('#').next().unwrap_or("");
        if let Some(eq) = code.find('=') {
            let bytes = code.as_bytes();
            let mut i = eq + 1;
            let mut in_string = false;
            while i < bytes.len() {
                let c = bytes[i];
                if c == b'"' {
                    in_string = !in_string;
                    i += 1;
                    continue;
                }
                let starts = !in_string
                    && (c.is_ascii_digit() || c == b'-')
                    && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric() && bytes[i - 1] != b'_');
                if starts {
                    let start = i;
                    i += 1;
                    while i < bytes.len()
                        && (bytes[i].is_ascii_digit() || b".eE+-_".contains(&bytes[i]))
                    {
                        i += 1;
                    }
                    if bytes[start..i].iter().any(u8::is_ascii_digit) {
                        found.push((offset + start..offset + i, index + 1));
                    }
                    continue;
                }
                i += 1;
            }
        }
        offset += line.len();
    }
    found
}

fn replacement() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e300".to_string()),
        Just("-1e300".to_string()),
        Just("0".to_string()),
        Just("-0.0".to_string()),
        Just("5e-324".to_string()),
        Just("4294967296".to_string()),
        Just("-1".to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
        "[a-z\\[\\]\"{}=,.]{0,6}",
    ]
}

/// The error's line lies inside the file.
fn names_a_line(e: &FileError, source: &str) -> bool {
    e.line >= 1 && e.line <= source.lines().count().max(1)
}

proptest! {
    // A fixed seed: CI explores the same cases every run (the same result bit for bit); raise
    // the cases or change the seed to explore further.
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(18),
        ..ProptestConfig::default()
    })]

    #[test]
    fn one_number_changed_in_a_shipped_file_is_parsed_or_refused_at_a_line(
        file in 0usize..11,
        pick in any::<proptest::sample::Index>(),
        value in replacement(),
    ) {
        let files = shipped();
        let (path, parse) = &files[file % files.len()];
        let source = std::fs::read_to_string(path).unwrap();
        let spots = numbers(&source);
        prop_assume!(!spots.is_empty());
        let (range, line) = spots[pick.index(spots.len())].clone();
        let mut mutated = source.clone();
        mutated.replace_range(range, &value);
        match parse(&mutated, path) {
            Ok(()) => prop_assert!(
                !["nan", "inf", "-inf"].contains(&value.as_str()),
                "{}:{line}: a non-finite value was accepted", path.display()
            ),
            Err(e) => {
                prop_assert!(names_a_line(&e, &mutated), "{e} names no line of the file");
                if ["nan", "inf", "-inf"].contains(&value.as_str()) {
                    prop_assert_eq!(e.line, line, "{} (non-finite at line {})", e, line);
                }
            }
        }
    }

    #[test]
    fn arbitrary_text_never_panics_a_parser(text in "\\PC{0,200}", file in 0usize..11) {
        let files = shipped();
        let (path, parse) = &files[file % files.len()];
        if let Err(e) = parse(&text, path) {
            prop_assert!(e.line <= text.lines().count().max(1), "{e}");
        }
    }

    #[test]
    fn a_joint_state_survives_the_wire_and_its_truncations_are_errors(
        names in proptest::collection::vec("[a-z_]{0,12}", 0..8),
        values in proptest::collection::vec(any::<f64>(), 0..8),
        sec in any::<i32>(),
        nanosec in 0u32..1_000_000_000,
        cut in any::<proptest::sample::Index>(),
    ) {
        let m = JointState {
            header: Header { stamp: Time { sec, nanosec }, frame_id: "tc".into() },
            name: names.clone(),
            position: values.clone(),
            velocity: values.iter().map(|v| v * 0.5).collect(),
            effort: Vec::new(),
        };
        let bytes = m.encode();
        let back = JointState::decode(&bytes).unwrap();
        prop_assert_eq!(&back.name, &m.name);
        prop_assert_eq!(back.header, m.header.clone());
        prop_assert!(back.position.iter().zip(&m.position).all(|(a, b)| a.to_bits() == b.to_bits()));
        let end = cut.index(bytes.len());
        // A payload cut short of its last field's bytes (padding aside) never decodes.
        if end + 8 <= bytes.len() {
            prop_assert!(JointState::decode(&bytes[..end]).is_err());
        }
    }
}

#[test]
fn the_number_finder_finds_the_numbers_of_a_shipped_scenario() {
    let source = "a = 1.5\nb = [1, -2e3, 3]\nname = \"cube-120g\" # 7\n[x]\nc = 4_000\n";
    let found: Vec<&str> = numbers(source)
        .into_iter()
        .map(|(r, _)| &source[r])
        .collect();
    assert_eq!(found, ["1.5", "1", "-2e3", "3", "4_000"]);
}
