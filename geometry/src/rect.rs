//! The rectangles of full-frame pixels that regions, read-outs and searches are made of.

/// An axis-aligned rectangle of full-frame pixels: columns `x0..x1`, rows `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// First column.
    pub x0: i32,
    /// First row.
    pub y0: i32,
    /// One past the last column.
    pub x1: i32,
    /// One past the last row.
    pub y1: i32,
}

impl Rect {
    /// A square of side `side` centred on (`cx`, `cy`).
    pub fn square(cx: f64, cy: f64, side: f64) -> Self {
        let h = 0.5 * side;
        Self {
            x0: (cx - h).floor() as i32,
            y0: (cy - h).floor() as i32,
            x1: (cx + h).ceil() as i32,
            y1: (cy + h).ceil() as i32,
        }
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &Rect) -> Rect {
        Rect {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// The smallest rectangle holding all of `rects` (empty at the origin for none).
    pub fn bounding(rects: &[Rect]) -> Rect {
        rects
            .iter()
            .copied()
            .reduce(|u, r| u.union(&r))
            .unwrap_or(Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            })
    }

    /// A `width` × `height` read-out at (`x`, `y`); `None` beyond `i32`.
    pub(crate) fn read_out(x: u32, y: u32, width: u32, height: u32) -> Option<Rect> {
        Some(Rect {
            x0: i32::try_from(x).ok()?,
            y0: i32::try_from(y).ok()?,
            x1: i32::try_from(x.checked_add(width)?).ok()?,
            y1: i32::try_from(y.checked_add(height)?).ok()?,
        })
    }

    /// Grown by `by` pixels on every side.
    pub fn grown(&self, by: i32) -> Rect {
        Rect {
            x0: self.x0 - by,
            y0: self.y0 - by,
            x1: self.x1 + by,
            y1: self.y1 + by,
        }
    }

    /// The overlap of two rectangles (possibly empty).
    pub fn intersect(&self, other: &Rect) -> Rect {
        Rect {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        }
    }

    /// Width (0 when empty).
    pub fn width(&self) -> usize {
        (self.x1 as i64 - self.x0 as i64).max(0) as usize
    }

    /// Height (0 when empty).
    pub fn height(&self) -> usize {
        (self.y1 as i64 - self.y0 as i64).max(0) as usize
    }

    /// Whether the rectangle holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }

    /// Whether a (sub-pixel) point lies inside.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 as f64 && y >= self.y0 as f64 && x < self.x1 as f64 && y < self.y1 as f64
    }
}
