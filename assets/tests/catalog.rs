//! The committed catalog against the paper's criteria, recomputed from scratch, and the
//! texture against its own mapping file.

use ctwin_assets::catalog::{COMMITTED_JSON, Catalog};
use ctwin_assets::geometry;
use ctwin_assets::selection::{KEPT_FIRST_WAVE, cycled_along_row, select_first_wave};
use ctwin_assets::texture::{TextureMap, render_texture};
use ctwin_assets::unit::{Unit, correlation, distinguishable, distinguishable_in_place};
use std::collections::HashSet;

fn committed() -> Catalog {
    Catalog::committed().expect("the committed catalog parses")
}

#[test]
fn regenerating_reproduces_the_committed_file_byte_for_byte() {
    let generated = Catalog::generate().to_json();
    assert!(
        generated == COMMITTED_JSON,
        "assets/markers.json is stale: run `ctwin markers generate`"
    );
    // And generation is deterministic.
    assert_eq!(Catalog::generate(), Catalog::generate());
}

#[test]
fn every_cycled_unit_meets_both_criteria_in_both_arrangements() {
    let c = committed();
    let e = c.element_set();
    let units: Vec<Unit> = c.cycled_units.iter().map(|u| Unit(*u)).collect();
    let arrangements = |u: &Unit| [u.template(&e), u.swapped().template(&e)];
    for (i, u) in units.iter().enumerate() {
        let [t, partner] = arrangements(u);
        assert!(
            t.centre_edges() >= 4 && partner.centre_edges() >= 4,
            "cycled unit {i} fails criterion (i)"
        );
        assert!(
            distinguishable_in_place(t, partner) && distinguishable_in_place(partner, t),
            "cycled unit {i}'s two arrangements fail criterion (ii)"
        );
        for (j, v) in units.iter().enumerate().take(i) {
            assert!(
                cycled_along_row(u, v, &e),
                "cycled units {i} and {j} fail criterion (ii) along a row"
            );
        }
    }
    // The kept first-wave units also meet the stricter first-wave rule among themselves.
    let first: Vec<_> = units[..KEPT_FIRST_WAVE]
        .iter()
        .flat_map(arrangements)
        .collect();
    for (i, t) in first.iter().enumerate() {
        for (j, other) in first.iter().enumerate().take(i) {
            assert!(
                distinguishable(*t, *other),
                "first-wave templates {i} and {j} fail criterion (ii)"
            );
        }
    }
    assert_eq!(c.counts.cycled, c.cycled_units.len());
}

#[test]
fn the_catalog_has_at_least_the_papers_counts() {
    // Paper §II.C: 69 cycled and 166 distinctive units, 1862 markers.
    let c = committed();
    assert!(c.counts.cycled >= 69, "{} cycled units", c.counts.cycled);
    assert!(
        c.counts.distinctive >= 166,
        "{} distinctive",
        c.counts.distinctive
    );
    assert!(c.counts.markers >= 1862, "{} markers", c.counts.markers);
    // And the greedy first wave alone falls short of it: the local search is what gets there.
    let first = select_first_wave(&c.element_set());
    assert!(first.len() < 69, "{}", first.len());
    assert_eq!(
        &c.cycled_units[..KEPT_FIRST_WAVE],
        &first[..KEPT_FIRST_WAVE]
            .iter()
            .map(|u| u.0)
            .collect::<Vec<_>>()[..]
    );
}

#[test]
fn every_distinctive_unit_meets_both_criteria() {
    let c = committed();
    let e = c.element_set();
    let templates: Vec<_> = c
        .distinctive_units
        .iter()
        .map(|u| Unit(*u).template(&e))
        .collect();
    for (i, t) in templates.iter().enumerate() {
        assert!(
            t.centre_edges() >= 4,
            "distinctive unit {i} fails criterion (i)"
        );
        for (j, other) in templates.iter().enumerate().take(i) {
            assert!(
                distinguishable_in_place(*t, *other),
                "distinctive units {i} and {j}: {}",
                correlation(*t, *other)
            );
        }
    }
    assert_eq!(c.counts.groups, c.distinctive_units.len() / 6);
    assert_eq!(c.counts.markers, c.counts.cycled * c.counts.groups);
}

#[test]
fn the_checks_reject_a_known_bad_pair() {
    let c = committed();
    let e = c.element_set();
    let u = Unit(c.distinctive_units[0]);
    // The same unit with one element changed shares three quadrants: correlation ≥ 0.5.
    let mut v = u;
    v.0[3] = (v.0[3] + 1) % 26;
    assert!(!distinguishable_in_place(u.template(&e), v.template(&e)));
    // A unit and its half turn cannot be told apart by the cycled-unit check.
    let t = Unit(c.cycled_units[0]).template(&e);
    assert!(!distinguishable(t, t.rotated().rotated()));
    // A straight edge through the centre fails criterion (i).
    assert!(Unit([0, 0, 0, 0]).template(&e).centre_edges() < 4);
}

#[test]
fn markers_have_unique_ids_and_six_distinct_distinctive_units() {
    let c = committed();
    assert!(c.default_markers.len() >= 15);
    let ids: HashSet<u32> = c.default_markers.iter().map(|m| m.id).collect();
    assert_eq!(ids.len(), c.default_markers.len());
    let cycled: HashSet<usize> = c.default_markers.iter().map(|m| m.cycled).collect();
    let groups: HashSet<usize> = c
        .default_markers
        .iter()
        .map(|m| m.distinctive[0] / 6)
        .collect();
    assert_eq!(
        (cycled.len(), groups.len()),
        (3, 5),
        "5 distinctive groups × 3 cycled units"
    );
    for id in (0..c.counts.markers as u32).step_by(7) {
        let m = c.marker(id).unwrap();
        let set: HashSet<Unit> = m.distinctive.iter().copied().collect();
        assert_eq!(set.len(), 6, "marker {id}");
        assert_eq!(m.id, id);
    }
    assert!(c.marker(c.counts.markers as u32).is_err());
}

/// Sub-pixel position where a row (or column) of grey values crosses mid-grey, searching
/// outward from `start` towards `start + dir·reach`.
fn crossing(profile: impl Fn(f64) -> f64, from: f64, to: f64) -> Option<f64> {
    let steps = ((to - from).abs() * 4.0).ceil() as usize;
    let at = |k: usize| from + (to - from) * k as f64 / steps as f64;
    for k in 0..steps {
        let (a, b) = (profile(at(k)) - 127.5, profile(at(k + 1)) - 127.5);
        if a == 0.0 {
            return Some(at(k));
        }
        if a * b < 0.0 {
            return Some(at(k) + (at(k + 1) - at(k)) * a / (a - b));
        }
    }
    None
}

#[test]
fn texture_corners_are_x_corners_where_the_mapping_file_says() {
    let c = committed();
    let e = c.element_set();
    let design = c.marker(c.default_markers[4].id).unwrap();
    let (img, map) = render_texture(&e, &design, 40.0).unwrap();
    // Round trip through PNG and the JSON text, as an outside renderer would read them.
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let img = image::load_from_memory(&png).unwrap().to_luma8();
    let map: TextureMap = serde_json::from_str(&serde_json::to_string(&map).unwrap()).unwrap();
    // Bilinear sampling at continuous image coordinates (pixel centres at i + 0.5).
    let sample = |x: f64, y: f64| {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor().max(0.0) as u32, fy.floor().max(0.0) as u32);
        let (x1, y1) = (
            (x0 + 1).min(img.width() - 1),
            (y0 + 1).min(img.height() - 1),
        );
        let (tx, ty) = (
            (fx - x0 as f64).clamp(0.0, 1.0),
            (fy - y0 as f64).clamp(0.0, 1.0),
        );
        let p = |x, y| img.get_pixel(x, y).0[0] as f64;
        (p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx) * (1.0 - ty)
            + (p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx) * ty
    };
    let cell = map.px_per_mm * geometry::ELEMENT * 1e3 / 4.0;
    let tau = 2.0 * std::f64::consts::PI;
    let mut worst: f64 = 0.0;
    for (i, p3) in geometry::corner_positions().iter().enumerate() {
        // Where the mapping file puts the 3-D corner.
        let angle = p3.y.atan2(p3.x);
        let u = (angle - map.column0_angle_rad).rem_euclid(tau) / tau * map.width_px as f64;
        let v = (map.v0_z_mm - p3.z * 1e3) * map.px_per_mm;
        assert!((u - map.corners[i].u).abs() < 1e-9 && (v - map.corners[i].v).abs() < 1e-9);
        // X-corner: the four quadrant cells alternate.
        let d = 0.5 * cell;
        let q = [
            sample(u - d, v - d),
            sample(u + d, v - d),
            sample(u + d, v + d),
            sample(u - d, v + d),
        ];
        let dark = q.map(|g| g < 127.5);
        assert!(
            dark[0] == dark[2] && dark[1] == dark[3] && dark[0] != dark[1],
            "corner {i} is not an X-corner: {q:?}"
        );
        // Measure the two edge lines from the image: the vertical one along rows ±d/2 off the
        // centre line, the horizontal one along columns.
        let vertical = crossing(|x| sample(x, v - 0.5 * d), u - d, u + d).unwrap();
        let horizontal = crossing(|y| sample(u - 0.5 * d, y), v - d, v + d).unwrap();
        worst = worst.max((vertical - u).abs()).max((horizontal - v).abs());
    }
    eprintln!(
        "texture corners vs the mapping file: worst {worst:.3} px at {:.3} px/mm",
        map.px_per_mm
    );
    assert!(worst <= 0.5, "{worst}");
}

/// Regression (`ctwin track --catalog` panicked with an index out of bounds): a catalog whose
/// counts, indices or default ids disagree with its lists is refused when read, naming the
/// field, and a marker id past the lists is an error rather than a panic.
#[test]
fn regression_inconsistent_catalog_is_refused_when_read() {
    let good: serde_json::Value = serde_json::from_str(COMMITTED_JSON).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        Catalog::from_json(&v.to_string())
    };
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "counts.groups",
            Box::new(|v| v["counts"]["groups"] = 999.into()),
        ),
        (
            "counts.cycled",
            Box::new(|v| v["counts"]["cycled"] = 3.into()),
        ),
        (
            "counts.markers",
            Box::new(|v| v["counts"]["markers"] = 100_000.into()),
        ),
        (
            "cycled_units[2]",
            Box::new(|v| v["cycled_units"][2][1] = 40.into()),
        ),
        (
            "default_markers[4].cycled",
            Box::new(|v| v["default_markers"][4]["cycled"] = 500.into()),
        ),
        (
            "default_markers[1].id",
            Box::new(|v| v["default_markers"][1]["id"] = 7.into()),
        ),
        (
            "elements[3].rows[0]",
            Box::new(|v| v["elements"][3]["rows"][0] = "#x#.".into()),
        ),
    ];
    for (field, f) in cases {
        let e = edit(&*f).expect_err(field).to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    // Lists shortened behind validation's back: ids past them are errors, not panics.
    let mut c = committed();
    c.cycled_units.truncate(1);
    assert!(c.marker(1500).is_err());
    assert!(c.default_set().is_err());
    assert_eq!(committed().default_set().unwrap().len(), 15);
}
