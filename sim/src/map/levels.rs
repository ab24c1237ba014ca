//! Cells that hold more than one level: where a road passes over another
//! (an overpass, a ramp over a street), one raster cell covers two surfaces
//! at different heights. The flat raster marks such a cell [`LAYERED`] and
//! the surfaces live here, sorted by cell index; a query from a car at height
//! `z` reads the surface nearest to `z`. Flat towns have none, so their
//! rasters, frames and costs do not change.

/// Two surfaces painted on one cell are different levels when their heights
/// differ by more than this (m): more than a road's camber or a junction's
/// slope, less than any bridge's clearance.
pub const LEVEL_GAP_M: f64 = 2.5;

/// The cell byte of a cell with more than one level.
pub const LAYERED: u8 = 4;

/// Levels a cell keeps; a fourth road stacked over one cell merges into the
/// nearest level (no CARLA town stacks more than three).
pub const MAX_LEVELS: usize = 3;

/// The surfaces of one layered cell, lowest first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelCell {
    /// Index of the cell (`v * width + u`).
    pub index: u32,
    /// How many of `z`/`class` are in use (2..=[`MAX_LEVELS`]).
    pub count: u8,
    /// Height of each surface (m).
    pub z: [f32; MAX_LEVELS],
    /// Class byte of each surface.
    pub class: [u8; MAX_LEVELS],
}

impl LevelCell {
    /// The class byte of the surface nearest to height `z`, or 0 (off road)
    /// when none is within [`LEVEL_GAP_M`]: the car is between levels.
    pub fn class_near(&self, z: f64) -> u8 {
        let mut best = (f64::INFINITY, 0u8);
        for i in 0..usize::from(self.count) {
            let d = (f64::from(self.z[i]) - z).abs();
            if d < best.0 {
                best = (d, self.class[i]);
            }
        }
        if best.0 <= LEVEL_GAP_M {
            best.1
        } else {
            0
        }
    }

    /// The class byte of the highest surface (what a picture from above shows).
    pub fn top(&self) -> u8 {
        self.class[usize::from(self.count) - 1]
    }
}

/// Painting state while a raster is built: each cell's height so far and the
/// cells that turned out to hold several levels.
pub(crate) struct LevelBuilder {
    z: Vec<f32>,
    extra: std::collections::BTreeMap<u32, Vec<(f32, u8)>>,
}

impl LevelBuilder {
    pub(crate) fn new(cells: usize) -> LevelBuilder {
        LevelBuilder {
            z: vec![f32::NAN; cells],
            extra: std::collections::BTreeMap::new(),
        }
    }

    /// Paints `class` at height `z` into cell `i` of `cells`: over the level
    /// within [`LEVEL_GAP_M`] if there is one, else as a new level.
    pub(crate) fn paint(&mut self, cells: &mut [u8], i: usize, class: u8, z: f32) {
        let gap = LEVEL_GAP_M as f32;
        if cells[i] == LAYERED {
            let levels = self
                .extra
                .get_mut(&(i as u32))
                .expect("layered cells are listed");
            paint_level(levels, class, z);
            return;
        }
        let old = self.z[i];
        if old.is_nan() || (old - z).abs() <= gap {
            cells[i] = class;
            self.z[i] = z;
        } else {
            let levels = vec![(old, cells[i]), (z, class)];
            self.extra.insert(i as u32, levels);
            cells[i] = LAYERED;
        }
    }

    /// The layered cells, sorted by index, lowest level first.
    pub(crate) fn finish(self) -> Vec<LevelCell> {
        self.extra
            .into_iter()
            .map(|(index, mut levels)| {
                levels.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut cell = LevelCell {
                    index,
                    count: levels.len() as u8,
                    z: [0.0; MAX_LEVELS],
                    class: [0; MAX_LEVELS],
                };
                for (k, (z, c)) in levels.into_iter().enumerate() {
                    cell.z[k] = z;
                    cell.class[k] = c;
                }
                cell
            })
            .collect()
    }
}

fn paint_level(levels: &mut Vec<(f32, u8)>, class: u8, z: f32) {
    let gap = LEVEL_GAP_M as f32;
    let (k, d) = levels
        .iter()
        .map(|l| (l.0 - z).abs())
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a layered cell has levels");
    if d <= gap || levels.len() == MAX_LEVELS {
        levels[k] = (z, class);
    } else {
        levels.push((z, class));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surfaces_at_different_heights_become_levels() {
        let mut cells = vec![0u8; 4];
        let mut b = LevelBuilder::new(4);
        b.paint(&mut cells, 1, 1, 7.0); // a bridge's border
        b.paint(&mut cells, 1, 2, 0.0); // the street below
        b.paint(&mut cells, 1, 3, 0.3); // its marking, same level
        b.paint(&mut cells, 2, 1, 0.0);
        b.paint(&mut cells, 2, 2, 1.0); // same level: painted over
        assert_eq!(cells, vec![0, LAYERED, 2, 0]);
        let levels = b.finish();
        assert_eq!(levels.len(), 1);
        let c = levels[0];
        assert_eq!((c.index, c.count), (1, 2));
        assert_eq!(c.class_near(0.0), 3, "the street's marking below");
        assert_eq!(c.class_near(6.5), 1, "the border above");
        assert_eq!(c.class_near(4.6), 1, "nearest is the bridge");
        assert_eq!(c.class_near(3.5), 0, "between the levels");
        assert_eq!(c.class_near(20.0), 0, "no surface within the gap");
        assert_eq!(c.top(), 1);
    }

    #[test]
    fn a_fourth_level_merges_into_the_nearest() {
        let mut cells = vec![0u8; 1];
        let mut b = LevelBuilder::new(1);
        for (k, z) in [0.0, 6.0, 12.0, 18.5].into_iter().enumerate() {
            b.paint(&mut cells, 0, k as u8 % 3 + 1, z);
        }
        let c = b.finish()[0];
        assert_eq!(c.count as usize, MAX_LEVELS);
        assert_eq!(c.z[2], 18.5);
    }
}
