//! The one error type of the crate. Every variant names the file (or the
//! embedded fixture) it came from, what was expected and what was found.

use std::path::PathBuf;

/// Where a piece of input came from: a file on disk, or a fixture compiled
/// into the crate (`embedded:fixtures/maps/default.xodr`).
pub type Source = PathBuf;

/// Everything that can go wrong loading a map, a vehicle or a route file.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read at all.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: Source,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The OpenDRIVE file is not a usable map (xodr's message carries the
    /// line:column for XML syntax errors).
    #[error("{path}: not a valid OpenDRIVE map: {message}")]
    OpenDrive {
        /// The file.
        path: Source,
        /// What the importer reported, with its position where it has one.
        message: String,
    },
    /// The map parsed but has nothing to drive on.
    #[error("{path}: expected at least one driving lane, found {found}")]
    NoDrivingLanes {
        /// The file.
        path: Source,
        /// What was found instead.
        found: String,
    },
    /// XML that is not well-formed (URDF).
    #[error("{path}:{line}:{column}: malformed XML: {message}")]
    Xml {
        /// The file.
        path: Source,
        /// 1-based line.
        line: u32,
        /// 1-based column.
        column: u32,
        /// The parser's message.
        message: String,
    },
    /// A URDF that parses but does not describe a car we can drive.
    #[error("{path}: URDF {element}: expected {expected}, found {found}")]
    Urdf {
        /// The file.
        path: Source,
        /// The element, e.g. `joint "front_left_steer"`.
        element: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// TOML that does not parse or does not match its schema.
    #[error("{path}:{line}:{column}: {message}")]
    Toml {
        /// The file.
        path: Source,
        /// 1-based line (0 when the parser gave no position).
        line: usize,
        /// 1-based column (0 when the parser gave no position).
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A value in a TOML file is out of range.
    #[error("{path}: {key}: expected {expected}, found {found}")]
    BadValue {
        /// The file.
        path: Source,
        /// The key, e.g. `longitudinal.mass_kg`.
        key: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// A route that cannot be resolved on its map.
    #[error("{path}: route {route:?}: {reason}")]
    Route {
        /// The routes file.
        path: Source,
        /// The route's name.
        route: String,
        /// Why it does not resolve (names the road/lane or the pair of lanes).
        reason: String,
    },
    /// No routes file ships for this map (pass one).
    #[error("no routes file ships for map {map:?} (the project has routes for: default, town01, town02, town07); pass a routes TOML")]
    NoRoutes {
        /// The map's name.
        map: String,
    },
    /// A named map (`town07`) whose folder is missing.
    #[error("map {name:?}: looked for {looked:?} and found nothing; set REINS_SHARED or pass a path to a .xodr")]
    MapNotFound {
        /// The name asked for.
        name: String,
        /// Where it looked.
        looked: PathBuf,
    },
    /// A map on which no random route fits the asked-for length.
    #[error("map {map:?}: no random route: expected {expected}, found {found}")]
    NoRandomRoute {
        /// The map's name.
        map: String,
        /// What was asked for (length range, drivable lanes only).
        expected: String,
        /// What the walks found instead.
        found: String,
    },
    /// Writing a picture failed.
    #[error("{path}: cannot write picture: {message}")]
    Picture {
        /// The output file.
        path: Source,
        /// The encoder's message.
        message: String,
    },
}

impl SimError {
    /// A TOML error with the position converted from the parser's byte span.
    pub(crate) fn toml(path: &std::path::Path, text: &str, err: &toml::de::Error) -> Self {
        let (line, column) = match err.span() {
            Some(span) => line_col(text, span.start),
            None => (0, 0),
        };
        SimError::Toml {
            path: path.to_path_buf(),
            line,
            column,
            message: err.message().to_string(),
        }
    }
}

/// 1-based line and column of byte `offset` in `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}
