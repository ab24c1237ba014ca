//! A semantic raster of the whole map, built once at load. The BEV frame and
//! the off-road check sample it, so a step costs a few thousand table reads
//! however large the town is.
//!
//! Lanes paint by type ([`class_of_lane`], the table in [`crate::map`]);
//! where roads cross at different heights a cell keeps one surface per level
//! ([`super::LevelCell`]); [`Raster::class_at_height`] reads the one nearest
//! the car.

use super::levels::{LevelBuilder, LevelCell, LAYERED};
use super::MapLane;

/// Cell size (m). Half a BEV pixel, so a lane marking painted two cells wide
/// is never skipped by the frame's nearest-cell sampling.
pub const RASTER_M_PER_CELL: f64 = 0.25;

/// Margin around the lanes' bounds (m), so a car leaving the map samples
/// [`Class::OffRoad`] cells rather than falling off the array.
const PAD_M: f64 = 40.0;

/// Half-width of a painted lane marking (m).
const MARKING_HALF_WIDTH_M: f64 = 0.15;

/// What a cell holds. The numeric values are the raster's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Class {
    /// Nothing: grass, buildings, off the map. Driving here is a collision.
    OffRoad = 0,
    /// Sidewalk, curb, median, border: paved but not for cars (collision).
    Sidewalk = 1,
    /// Drivable surface: driving lanes and shoulders, parking, bike lanes.
    Road = 2,
    /// A painted lane boundary on the road (drivable).
    Marking = 3,
}

/// The class a lane of `kind` paints, `None` for a lane that paints nothing
/// (the table in [`crate::map`]).
pub fn class_of_lane(kind: xodr::LaneType) -> Option<Class> {
    use xodr::LaneType as T;
    if kind.is_drivable()
        || matches!(
            kind,
            T::Shoulder | T::Parking | T::Biking | T::Stop | T::Restricted | T::RoadWorks
        )
    {
        Some(Class::Road)
    } else if matches!(kind, T::Sidewalk | T::Curb | T::Median | T::Border) {
        Some(Class::Sidewalk)
    } else {
        None
    }
}

impl Class {
    /// Whether a car may stand on it.
    pub fn is_drivable(self) -> bool {
        matches!(self, Class::Road | Class::Marking)
    }
}

/// The rasterised map: row-major `u8` [`Class`] cells, row 0 at the minimum y;
/// a cell byte of [`LAYERED`] means the cell's surfaces are in `levels`.
#[derive(Debug, Clone)]
pub struct Raster {
    /// World x of the corner of cell (0, 0).
    pub x0: f64,
    /// World y of the corner of cell (0, 0).
    pub y0: f64,
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell classes, `height * width`.
    pub cells: Vec<u8>,
    /// The cells holding more than one level, sorted by index.
    pub levels: Vec<LevelCell>,
}

impl Raster {
    /// Rasterises `lanes`: sidewalks first, road over them, markings (the
    /// edges of driving lanes outside junctions) last.
    pub fn build(lanes: &[MapLane]) -> Raster {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for l in lanes {
            for (p, w) in l.points.iter().zip(&l.widths) {
                b[0] = b[0].min(p[0] - w);
                b[1] = b[1].min(p[1] - w);
                b[2] = b[2].max(p[0] + w);
                b[3] = b[3].max(p[1] + w);
            }
        }
        if !b[0].is_finite() {
            b = [0.0, 0.0, 1.0, 1.0];
        }
        let x0 = (b[0] - PAD_M).floor();
        let y0 = (b[1] - PAD_M).floor();
        let width = ((b[2] + PAD_M - x0) / RASTER_M_PER_CELL).ceil() as usize;
        let height = ((b[3] + PAD_M - y0) / RASTER_M_PER_CELL).ceil() as usize;
        let mut r = Raster {
            x0,
            y0,
            width,
            height,
            cells: vec![Class::OffRoad as u8; width * height],
            levels: Vec::new(),
        };
        let mut lv = LevelBuilder::new(width * height);
        for class in [Class::Sidewalk, Class::Road] {
            for l in lanes
                .iter()
                .filter(|l| class_of_lane(l.kind) == Some(class))
            {
                r.fill_lane(&mut lv, l, class);
            }
        }
        for l in lanes.iter().filter(|l| l.is_drivable() && !l.in_junction) {
            for side in [1.0, -1.0] {
                let edge = edge_points(l, side);
                for (k, seg) in edge.windows(2).enumerate() {
                    let z = quad_height(l, k);
                    r.stroke(
                        &mut lv,
                        seg[0],
                        seg[1],
                        z,
                        MARKING_HALF_WIDTH_M,
                        Class::Marking,
                    );
                }
            }
        }
        r.levels = lv.finish();
        r
    }

    /// The class at world (x, y) seen from above: on a cell with several
    /// levels, the highest. [`Class::OffRoad`] outside the raster.
    #[inline]
    pub fn class_at(&self, x: f64, y: f64) -> Class {
        match self.cell_index(x, y) {
            Some(i) => class_of(self.resolve(i, None)),
            None => Class::OffRoad,
        }
    }

    /// The class at world (x, y) for a car at height `z` (m): on a cell with
    /// several levels, the surface nearest to `z`, off road if none is within
    /// [`super::LEVEL_GAP_M`].
    #[inline]
    pub fn class_at_height(&self, x: f64, y: f64, z: f64) -> Class {
        match self.cell_index(x, y) {
            Some(i) => class_of(self.resolve(i, Some(z))),
            None => Class::OffRoad,
        }
    }

    /// The class byte of cell `i` for a car at height `z` (`None`: from above).
    #[inline]
    pub fn resolve(&self, i: usize, z: Option<f64>) -> u8 {
        let b = self.cells[i];
        if b != LAYERED {
            return b;
        }
        let k = self
            .levels
            .binary_search_by_key(&(i as u32), |c| c.index)
            .expect("a layered cell is listed");
        match z {
            Some(z) => self.levels[k].class_near(z),
            None => self.levels[k].top(),
        }
    }

    #[inline]
    fn cell_index(&self, x: f64, y: f64) -> Option<usize> {
        let u = (x - self.x0) / RASTER_M_PER_CELL;
        let v = (y - self.y0) / RASTER_M_PER_CELL;
        // Range test first, so truncation toward zero is the floor (and NaN fails it).
        if !(u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64) {
            return None;
        }
        Some(v as usize * self.width + u as usize)
    }

    fn cell_centre(&self, u: usize, v: usize) -> [f64; 2] {
        [
            self.x0 + (u as f64 + 0.5) * RASTER_M_PER_CELL,
            self.y0 + (v as f64 + 0.5) * RASTER_M_PER_CELL,
        ]
    }

    /// Cell index range covering [lo, hi] on one axis.
    fn span(&self, lo: f64, hi: f64, origin: f64, n: usize) -> std::ops::Range<usize> {
        let a = ((lo - origin) / RASTER_M_PER_CELL).floor().max(0.0) as usize;
        let b = (((hi - origin) / RASTER_M_PER_CELL).ceil().max(0.0) as usize).min(n);
        a.min(b)..b
    }

    fn fill_lane(&mut self, lv: &mut LevelBuilder, l: &MapLane, class: Class) {
        let left = edge_points(l, 1.0);
        let right = edge_points(l, -1.0);
        for i in 0..l.points.len().saturating_sub(1) {
            let z = quad_height(l, i);
            // Two triangles per quad: robust where a tight inner edge folds.
            self.fill_triangle(lv, [left[i], left[i + 1], right[i + 1]], z, class);
            self.fill_triangle(lv, [left[i], right[i + 1], right[i]], z, class);
        }
    }

    fn fill_triangle(&mut self, lv: &mut LevelBuilder, t: [[f64; 2]; 3], z: f32, class: Class) {
        let area = cross(t[0], t[1], t[2]);
        if area.abs() < 1e-12 {
            return;
        }
        let (xs, ys) = (t.map(|p| p[0]), t.map(|p| p[1]));
        let us = self.span(min3(xs), max3(xs), self.x0, self.width);
        let vs = self.span(min3(ys), max3(ys), self.y0, self.height);
        for v in vs {
            for u in us.clone() {
                let c = self.cell_centre(u, v);
                let (a, b, d) = (
                    cross(t[0], t[1], c),
                    cross(t[1], t[2], c),
                    cross(t[2], t[0], c),
                );
                let inside = if area > 0.0 {
                    a >= 0.0 && b >= 0.0 && d >= 0.0
                } else {
                    a <= 0.0 && b <= 0.0 && d <= 0.0
                };
                if inside {
                    lv.paint(&mut self.cells, v * self.width + u, class as u8, z);
                }
            }
        }
    }

    /// Paints every cell whose centre is within `half` of segment a-b.
    fn stroke(
        &mut self,
        lv: &mut LevelBuilder,
        a: [f64; 2],
        b: [f64; 2],
        z: f32,
        half: f64,
        class: Class,
    ) {
        let us = self.span(
            a[0].min(b[0]) - half,
            a[0].max(b[0]) + half,
            self.x0,
            self.width,
        );
        let vs = self.span(
            a[1].min(b[1]) - half,
            a[1].max(b[1]) + half,
            self.y0,
            self.height,
        );
        for v in vs {
            for u in us.clone() {
                let c = self.cell_centre(u, v);
                if seg_dist2(a, b, c) <= half * half {
                    lv.paint(&mut self.cells, v * self.width + u, class as u8, z);
                }
            }
        }
    }
}

#[inline]
pub(crate) fn class_of(b: u8) -> Class {
    match b {
        1 => Class::Sidewalk,
        2 => Class::Road,
        3 => Class::Marking,
        _ => Class::OffRoad,
    }
}

/// Height of the lane's quad from point `i` to `i + 1` (m).
fn quad_height(l: &MapLane, i: usize) -> f32 {
    let z = |k: usize| {
        l.heights
            .get(k)
            .or(l.heights.last())
            .copied()
            .unwrap_or(0.0)
    };
    (0.5 * (z(i) + z(i + 1))) as f32
}

/// The lane's left (`side` = 1) or right (-1) edge, travel direction.
pub(crate) fn edge_points(l: &MapLane, side: f64) -> Vec<[f64; 2]> {
    l.points
        .iter()
        .zip(&l.tangents)
        .zip(&l.widths)
        .map(|((p, t), w)| {
            let h = side * 0.5 * w;
            [p[0] - t[1] * h, p[1] + t[0] * h]
        })
        .collect()
}

fn cross(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

fn min3(v: [f64; 3]) -> f64 {
    v[0].min(v[1]).min(v[2])
}

fn max3(v: [f64; 3]) -> f64 {
    v[0].max(v[1]).max(v[2])
}

pub(crate) fn seg_dist2(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    d[0] * d[0] + d[1] * d[1]
}
