//! Maps: an OpenDRIVE file baked by `xodr` into lanes in travel direction,
//! plus a semantic raster of the whole town for the BEV frame and the
//! off-road check.
//!
//! Which lane types paint what ([`class_of_lane`]), in painting order:
//!
//! | lane type | class | why |
//! |---|---|---|
//! | sidewalk, curb, median, border | [`Class::Sidewalk`] | paved, not for cars: a collision |
//! | driving, bidirectional, bus, taxi, HOV, entry, exit, on/off/connecting ramp, slip lane, shared | [`Class::Road`] | traffic lanes (xodr's routing predicate) |
//! | shoulder, parking, biking, stop, restricted, road works | [`Class::Road`] | paved beside the traffic lanes: a car may stand there |
//! | none, tram, rail, special 1-3, unknown | not painted ([`Class::OffRoad`]) | no surface a car may use |
//!
//! Edges of traffic lanes outside junctions are painted [`Class::Marking`] last.
//! Where roads cross at different heights a cell keeps one surface per level
//! ([`LevelCell`]); [`Raster::class_at_height`] reads the one nearest the car.

mod levels;
mod raster;

use std::path::{Path, PathBuf};

pub use levels::{LevelCell, LAYERED, LEVEL_GAP_M, MAX_LEVELS};
pub use raster::{class_of_lane, Class, Raster, RASTER_M_PER_CELL};

use crate::error::SimError;

const EMBEDDED_DEFAULT: &str = include_str!("../../../fixtures/maps/default.xodr");

/// One baked lane, its centreline turned to run in the direction of travel.
#[derive(Debug, Clone)]
pub struct MapLane {
    /// xodr's id of the baked lane.
    pub id: xodr::LaneId,
    /// OpenDRIVE `<road id>`.
    pub road: String,
    /// OpenDRIVE `<lane id>` (negative right of the reference line).
    pub lane: i32,
    /// Lane-section index within the road.
    pub section: usize,
    /// Whether the road is a junction's connecting road.
    pub in_junction: bool,
    /// Lane type.
    pub kind: xodr::LaneType,
    /// Centreline in travel direction (x, y), metres.
    pub points: Vec<[f64; 2]>,
    /// Unit travel-direction tangents, parallel to `points`.
    pub tangents: Vec<[f64; 2]>,
    /// Lane width at each point (m).
    pub widths: Vec<f64>,
    /// Height of the centreline at each point (m): the road's elevation
    /// profile, which tells an overpass from the street below it.
    pub heights: Vec<f64>,
    /// Indices into [`Map::lanes`] of the lanes driven into off the end.
    pub successors: Vec<usize>,
}

impl MapLane {
    /// Length of the centreline (m).
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| dist(w[0], w[1])).sum()
    }

    /// Whether traffic drives on it (driving, bus, entry, ... lanes).
    pub fn is_drivable(&self) -> bool {
        self.kind.is_drivable()
    }
}

/// A loaded map: the road network, its lanes in travel direction and the
/// rasterised semantic layer.
pub struct Map {
    name: String,
    source: PathBuf,
    net: xodr::RoadNetwork,
    lanes: Vec<MapLane>,
    raster: Raster,
}

impl std::fmt::Debug for Map {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Map")
            .field("name", &self.name)
            .field("source", &self.source)
            .field("lanes", &self.lanes.len())
            .finish()
    }
}

impl Map {
    /// Loads an OpenDRIVE file; the map's name is the file stem, lowercased.
    pub fn load(path: &Path) -> Result<Map, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_lowercase())
            .unwrap_or_else(|| "map".to_string());
        Self::from_source(&text, &name, path)
    }

    /// The embedded default map (`fixtures/maps/default.xodr`).
    pub fn default_map() -> Map {
        Self::from_source(
            EMBEDDED_DEFAULT,
            "default",
            Path::new("embedded:fixtures/maps/default.xodr"),
        )
        .expect("the embedded default map is valid (tested)")
    }

    /// Parses OpenDRIVE text; `name` names the map and its source in errors.
    #[allow(clippy::should_implement_trait)] // takes a name too, not FromStr
    pub fn from_str(xml: &str, name: &str) -> Result<Map, SimError> {
        Self::from_source(xml, name, Path::new(name))
    }

    pub(crate) fn from_source(xml: &str, name: &str, source: &Path) -> Result<Map, SimError> {
        let net = xodr::load_str(xml).map_err(|e| SimError::OpenDrive {
            path: source.to_path_buf(),
            message: e.to_string(),
        })?;
        let lanes = bake_lanes(&net);
        let drivable = lanes.iter().filter(|l| l.is_drivable()).count();
        if drivable == 0 {
            return Err(SimError::NoDrivingLanes {
                path: source.to_path_buf(),
                found: format!("{} lanes, none drivable", lanes.len()),
            });
        }
        let raster = Raster::build(&lanes);
        Ok(Map {
            name: name.to_string(),
            source: source.to_path_buf(),
            net,
            lanes,
            raster,
        })
    }

    /// The map's name (`town07`, `default`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where it was loaded from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// The xodr network, for anything this crate does not wrap.
    pub fn network(&self) -> &xodr::RoadNetwork {
        &self.net
    }

    /// Every baked lane, in xodr's order, centrelines in travel direction.
    pub fn lanes(&self) -> &[MapLane] {
        &self.lanes
    }

    /// The semantic raster of the whole map.
    pub fn raster(&self) -> &Raster {
        &self.raster
    }

    /// Lanes (indices into [`Self::lanes`]) of OpenDRIVE road `road`, lane `lane`.
    pub fn find_lanes(&self, road: &str, lane: i32) -> impl Iterator<Item = usize> + '_ {
        let road = road.to_string();
        self.lanes
            .iter()
            .enumerate()
            .filter(move |(_, l)| l.road == road && l.lane == lane)
            .map(|(i, _)| i)
    }

    /// Axis-aligned bounds of every lane: (min x, min y, max x, max y).
    pub fn bounds(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in self.lanes.iter().flat_map(|l| l.points.iter()) {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
        }
        b
    }
}

pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A successor link is kept only where the lanes meet within this (m): the
/// importer can link a connector to a lane that starts tens of metres away
/// (Town02's connector 294 lane 1 to road 6, 42.7 m off, where a zero-length
/// first lane section confuses it), and a route through such a link would
/// jump across the map.
pub const JOIN_M: f64 = 0.5;

/// Turns xodr's lanes (stored in geometry direction) into travel-direction
/// lanes with successor indices; links whose lanes do not meet are dropped.
fn bake_lanes(net: &xodr::RoadNetwork) -> Vec<MapLane> {
    let mut lanes = bake_lanes_raw(net);
    let ends: Vec<Option<[f64; 2]>> = lanes.iter().map(|l| l.points.last().copied()).collect();
    let starts: Vec<Option<[f64; 2]>> = lanes.iter().map(|l| l.points.first().copied()).collect();
    for (i, l) in lanes.iter_mut().enumerate() {
        l.successors.retain(|&s| match (ends[i], starts[s]) {
            (Some(p), Some(q)) => dist(p, q) <= JOIN_M,
            _ => false,
        });
    }
    lanes
}

fn bake_lanes_raw(net: &xodr::RoadNetwork) -> Vec<MapLane> {
    let index_of: std::collections::BTreeMap<usize, usize> = net
        .lanes()
        .iter()
        .enumerate()
        .map(|(i, l)| (l.id.0, i))
        .collect();
    net.lanes()
        .iter()
        .map(|l| {
            let rl = net.road_lane(l.id);
            let road = rl.and_then(|r| net.road(r.road));
            let mut points: Vec<[f64; 2]> = l
                .center
                .points()
                .iter()
                .map(|p| [f64::from(p.x), f64::from(p.y)])
                .collect();
            let mut tangents: Vec<[f64; 2]> = l
                .center
                .tangents()
                .iter()
                .map(|t| [f64::from(t.x), f64::from(t.y)])
                .collect();
            let mut widths: Vec<f64> = (0..points.len())
                .map(|i| f64::from(*l.widths.get(i).or(l.widths.last()).unwrap_or(&l.width)))
                .collect();
            let mut heights: Vec<f64> = l.center.points().iter().map(|p| f64::from(p.z)).collect();
            if l.direction == xodr::Direction::Backward {
                points.reverse();
                widths.reverse();
                heights.reverse();
                tangents.reverse();
                for t in &mut tangents {
                    *t = [-t[0], -t[1]];
                }
            }
            MapLane {
                id: l.id,
                road: road.map(|r| r.od_id().to_string()).unwrap_or_default(),
                lane: rl.map_or(0, |r| r.od_id),
                section: rl.map_or(0, |r| r.section),
                in_junction: road.and_then(|r| r.junction()).is_some_and(|j| j != "-1"),
                kind: l.kind,
                points,
                tangents,
                widths,
                heights,
                successors: l
                    .successors
                    .iter()
                    .filter_map(|s| index_of.get(&s.0).copied())
                    .collect(),
            }
        })
        .collect()
}
