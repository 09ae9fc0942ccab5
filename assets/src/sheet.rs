//! Printable sheets: marker strips at 1:1 physical scale as SVG (millimetres), with ids, a
//! 10 mm scale bar and cut marks, to wrap around an 8 mm wrist.

use crate::catalog::MarkerDesign;
use crate::element::{CELLS, Element};
use crate::geometry;
use crate::texture::COLUMN0_ANGLE;
use std::fmt::Write;

/// Gap between strips and around the page content (mm).
const SPACING: f64 = 12.0;
/// Left margin (mm).
const MARGIN: f64 = 15.0;

fn rect(out: &mut String, x: f64, y: f64, w: f64, h: f64) {
    let _ = writeln!(
        out,
        r#"    <rect x="{x:.4}" y="{y:.4}" width="{w:.4}" height="{h:.4}"/>"#
    );
}

/// Black cells of one strip as rectangles, in mm, with the strip's top-left at the origin.
fn strip_cells(elements: &[Element], design: &MarkerDesign, out: &mut String) {
    let e_mm = geometry::ELEMENT * 1e3;
    let cell = e_mm / CELLS as f64;
    let top_z_mm = geometry::Z_MAX * 1e3;
    let x_of = |angle: f64| {
        (angle - COLUMN0_ANGLE).rem_euclid(2.0 * std::f64::consts::PI) / geometry::BETA * e_mm
    };
    // Draw element by element: (left angle of the element, top z, element).
    let width = geometry::CIRCUMFERENCE * 1e3;
    let mut place = |left_angle: f64, top_z: f64, element: Element| {
        let x0 = x_of(left_angle);
        let y0 = top_z_mm - top_z;
        for r in 0..CELLS {
            for c in 0..CELLS {
                if element.black(r, c) {
                    // The seam runs between cells of column 23: wrap what lies beyond it.
                    let mut x = x0 + c as f64 * cell;
                    if x >= width - 1e-9 {
                        x -= width;
                    }
                    rect(out, x, y0 + r as f64 * cell, cell, cell);
                }
            }
        }
    };
    for k in 0..geometry::CORNERS {
        let left = k as f64 * geometry::BETA;
        let (top, bottom) = if k % 2 == 1 { (0, 2) } else { (1, 3) };
        place(left, e_mm, elements[design.cycled.0[top] as usize]);
        place(left, 0.0, elements[design.cycled.0[bottom] as usize]);
    }
    let dz = geometry::DISTINCTIVE_Z * 1e3;
    for (k, unit) in design.distinctive.iter().enumerate() {
        let centre = geometry::corner_angle(4 * k);
        for slot in 0..4 {
            let left = if slot % 2 == 0 {
                centre - geometry::BETA
            } else {
                centre
            };
            let top = if slot < 2 { dz + e_mm } else { dz };
            place(left, top, elements[unit.0[slot] as usize]);
        }
    }
}

/// An SVG sheet with one strip per marker.
pub fn sheet_svg(elements: &[Element], designs: &[MarkerDesign]) -> String {
    let w = geometry::CIRCUMFERENCE * 1e3;
    let h = (geometry::Z_MAX - geometry::Z_MIN) * 1e3;
    let page_w = 210.0f64.max(w + 2.0 * MARGIN + 60.0);
    let page_h = MARGIN * 2.0 + 20.0 + designs.len() as f64 * (h + SPACING);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{page_w:.1}mm" height="{page_h:.1}mm" viewBox="0 0 {page_w:.1} {page_h:.1}">
  <title>ctwin wrist markers, 1:1 (print at 100 %, no scaling)</title>
  <rect x="0" y="0" width="{page_w:.1}" height="{page_h:.1}" fill="white"/>
  <g font-family="sans-serif" font-size="3" fill="black">
    <text x="{MARGIN}" y="{:.1}">ctwin wrist markers, radius 4 mm: strips {w:.2} mm wide. Print at 100 %, check the 10 mm bar, cut on the marks, wrap print side out with the label edge towards the gripper's base.</text>
  </g>"#,
        MARGIN - 5.0
    );
    // Scale bar.
    let _ = writeln!(
        out,
        r#"  <g stroke="black" stroke-width="0.3"><line x1="{MARGIN}" y1="{y:.1}" x2="{x2:.1}" y2="{y:.1}"/><line x1="{MARGIN}" y1="{y0:.1}" x2="{MARGIN}" y2="{y1:.1}"/><line x1="{x2:.1}" y1="{y0:.1}" x2="{x2:.1}" y2="{y1:.1}"/></g>
  <text x="{tx:.1}" y="{ty:.1}" font-family="sans-serif" font-size="3">10 mm</text>"#,
        y = MARGIN + 5.0,
        x2 = MARGIN + 10.0,
        y0 = MARGIN + 3.5,
        y1 = MARGIN + 6.5,
        tx = MARGIN + 12.0,
        ty = MARGIN + 6.0
    );
    for (i, design) in designs.iter().enumerate() {
        let x = MARGIN;
        let y = MARGIN + 20.0 + i as f64 * (h + SPACING);
        let _ = writeln!(
            out,
            r#"  <g transform="translate({x:.4} {y:.4})" fill="black">"#
        );
        strip_cells(elements, design, &mut out);
        let _ = writeln!(out, "  </g>");
        // Cut marks: short lines outside each corner of the strip.
        let mark = 3.0;
        let _ = write!(out, r#"  <g stroke="black" stroke-width="0.15">"#);
        for (cx, cy) in [(x, y), (x + w, y), (x, y + h), (x + w, y + h)] {
            let sx = if cx > x { 1.0 } else { -1.0 };
            let sy = if cy > y { 1.0 } else { -1.0 };
            let _ = write!(
                out,
                r#"<line x1="{:.4}" y1="{cy:.4}" x2="{:.4}" y2="{cy:.4}"/><line x1="{cx:.4}" y1="{:.4}" x2="{cx:.4}" y2="{:.4}"/>"#,
                cx + sx * 1.0,
                cx + sx * (1.0 + mark),
                cy + sy * 1.0,
                cy + sy * (1.0 + mark)
            );
        }
        let _ = writeln!(out, "</g>");
        let _ = writeln!(
            out,
            r#"  <text x="{:.2}" y="{:.2}" font-family="sans-serif" font-size="3.5">id {}</text>"#,
            x + w + 6.0,
            y + h / 2.0 + 1.2,
            design.id
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::Catalog;
    use crate::texture::{COLUMN0_ANGLE, is_black};

    /// The sheet is drawn by its own code (element by element); every rectangle must land on a
    /// black cell of the layout the texture samples, and together they must cover all of it.
    #[test]
    fn sheet_rectangles_are_exactly_the_black_cells_of_the_layout() {
        let catalog = Catalog::committed().unwrap();
        let e = catalog.element_set();
        let design = catalog.marker(17).unwrap();
        let svg = sheet_svg(&e, std::slice::from_ref(&design));
        let number = |s: &str, key: &str| -> f64 {
            let start = s.find(&format!("{key}=\"")).unwrap() + key.len() + 2;
            s[start..].split('"').next().unwrap().parse().unwrap()
        };
        let e_mm = geometry::ELEMENT * 1e3;
        let (mut area, mut count) = (0.0, 0);
        for line in svg
            .lines()
            .filter(|l| l.trim_start().starts_with("<rect x=") && !l.contains("fill"))
        {
            let (x, y, w, h) = (
                number(line, "x"),
                number(line, "y"),
                number(line, "width"),
                number(line, "height"),
            );
            assert!((w - e_mm / 4.0).abs() < 1e-3 && (h - e_mm / 4.0).abs() < 1e-3);
            let (cx, cy) = (x + w / 2.0, y + h / 2.0);
            let angle = COLUMN0_ANGLE + cx / e_mm * geometry::BETA;
            let z = (geometry::Z_MAX * 1e3 - cy) * 1e-3;
            assert!(
                is_black(&e, &design, angle, z),
                "rect at ({x}, {y}) is not on a black cell"
            );
            assert!(x >= -1e-9 && x + w <= geometry::CIRCUMFERENCE * 1e3 + 1e-3);
            area += w * h;
            count += 1;
        }
        // Black area of the layout by fine sampling.
        let (nu, nv) = (2400, 600);
        let height = (geometry::Z_MAX - geometry::Z_MIN) * 1e3;
        let width = geometry::CIRCUMFERENCE * 1e3;
        let mut black = 0usize;
        for i in 0..nu {
            for j in 0..nv {
                let angle =
                    COLUMN0_ANGLE + (i as f64 + 0.5) / nu as f64 * 2.0 * std::f64::consts::PI;
                let z = geometry::Z_MAX - (j as f64 + 0.5) / nv as f64 * height * 1e-3;
                black += is_black(&e, &design, angle, z) as usize;
            }
        }
        let sampled = black as f64 / (nu * nv) as f64 * width * height;
        assert!(count > 100);
        assert!(
            (area - sampled).abs() < 0.01 * sampled,
            "{area} vs {sampled} mm²"
        );
    }
}
