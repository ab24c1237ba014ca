//! Routes: the shipped route files resolve on their maps with the paper's
//! structure (A, B1..B4 its consecutive quarters, then the test routes in
//! the paper's order), and a route that cannot be resolved is an error naming
//! it. The junction and category rules are in route_files.rs.
mod common;

use std::path::Path;
use std::sync::Arc;

use sim::{Map, RouteCategory, RouteSet, SimError};

const TESTS: [(&str, RouteCategory); 10] = [
    ("D", RouteCategory::Straight),
    ("E", RouteCategory::Straight),
    ("G", RouteCategory::Straight),
    ("H", RouteCategory::Straight),
    ("I", RouteCategory::OneTurn),
    ("J", RouteCategory::OneTurn),
    ("K", RouteCategory::OneTurn),
    ("L", RouteCategory::OneTurn),
    ("C", RouteCategory::MultiTurn),
    ("F", RouteCategory::MultiTurn),
];

/// `tests`: the test routes the file holds, in the paper's order.
fn check_structure(routes: &RouteSet, tests: &[&str]) {
    let names: Vec<&str> = routes.routes().iter().map(|r| r.name.as_str()).collect();
    let mut expected = vec!["A", "B1", "B2", "B3", "B4"];
    expected.extend(tests);
    assert_eq!(names, expected);
    let a = routes.get("A").unwrap();
    assert_eq!(a.category, RouteCategory::FullRoute);
    assert!(
        (700.0..=1400.0).contains(&a.length_m()),
        "A is {} m",
        a.length_m()
    );
    // B1..B4 are consecutive quarters of A.
    let mut s = 0.0;
    for b in ["B1", "B2", "B3", "B4"] {
        let r = routes.get(b).unwrap();
        assert_eq!(r.category, RouteCategory::TrainingSection);
        let start = a.path.point_at(s);
        assert!(
            (r.path.point(0)[0] - start[0]).abs() < 1e-6
                && (r.path.point(0)[1] - start[1]).abs() < 1e-6,
            "{b} does not start where the previous quarter ends"
        );
        assert!((r.length_m() - a.length_m() / 4.0).abs() < 1e-6, "{b}");
        s += r.length_m();
    }
    assert!((s - a.length_m()).abs() < 1e-6);
    for r in routes.routes().iter().skip(5) {
        let (_, cat) = TESTS.iter().find(|(n, _)| *n == r.name).unwrap();
        assert_eq!(r.category, *cat, "{}", r.name);
        assert!(r.length_m() > 50.0, "{} is {} m", r.name, r.length_m());
    }
}

const ALL_TESTS: [&str; 10] = ["D", "E", "G", "H", "I", "J", "K", "L", "C", "F"];

fn shipped(name: &str) -> RouteSet {
    let map = Arc::new(sim::maps::load(name).unwrap_or_else(|e| panic!("{name}: {e}")));
    common::routes(&map)
}

#[test]
fn default_routes_have_the_papers_structure() {
    check_structure(&shipped("default"), &ALL_TESTS);
}

#[test]
fn town07_routes_have_the_papers_structure() {
    check_structure(&shipped("town07"), &ALL_TESTS);
}

#[test]
fn town01_routes_have_the_papers_structure() {
    check_structure(&shipped("town01"), &ALL_TESTS);
}

#[test]
fn town02_routes_have_the_papers_structure() {
    // Town02 has no Multi-Turn route off A's roads (see its file's header).
    check_structure(&shipped("town02"), &ALL_TESTS[..8]);
}

#[test]
fn category_names_are_the_papers() {
    assert_eq!(RouteCategory::OneTurn.to_string(), "One-Turn");
    assert_eq!(RouteCategory::MultiTurn.to_string(), "Multi-Turn");
    assert_eq!(RouteCategory::FullRoute.to_string(), "Full Route");
    assert_eq!(RouteCategory::Straight.to_string(), "Straight");
}

fn err_of(toml: &str) -> SimError {
    let m = Map::default_map();
    RouteSet::from_str(toml, Path::new("routes/x.toml"), &m).unwrap_err()
}

#[test]
fn unresolvable_routes_are_errors_naming_the_route() {
    let e = err_of("[[route]]\nname = \"Z\"\ncategory = \"Straight\"\npath = [\"999:-1\"]\n");
    assert!(
        matches!(&e, SimError::Route { route, reason, .. } if route == "Z" && reason.contains("999")),
        "{e}"
    );
    assert!(
        e.to_string().starts_with("routes/x.toml: route \"Z\""),
        "{e}"
    );
    // Road 12 northbound and road 6 are not joined by any connector (12 ends at J2).
    let e =
        err_of("[[route]]\nname = \"Y\"\ncategory = \"Straight\"\npath = [\"12:-1\", \"6:-1\"]\n");
    assert!(
        matches!(&e, SimError::Route { route, reason, .. } if route == "Y" && reason.contains("no lane-graph connection")),
        "{e}"
    );
    let e = err_of("[[route]]\nname = \"X\"\ncategory = \"Straight\"\npath = [\"12:-2\"]\n");
    assert!(e.to_string().contains("sidewalk"), "{e}");
    let e = err_of("[[route]]\nname = \"W\"\ncategory = \"Sideways\"\npath = [\"12:-1\"]\n");
    assert!(e.to_string().contains("Sideways"), "{e}");
    let e = err_of("[[route]]\nname = \"V\"\ncategory = \"Straight\"\nsection_of = \"A\"\npart = 1\nparts = 4\n");
    assert!(e.to_string().contains("no such route"), "{e}");
    let e = err_of(
        "[[route]]\nname = \"U\"\ncategory = \"Straight\"\npath = [\"12:-1\"]\nstart_m = 500.0\n",
    );
    assert!(e.to_string().contains("start_m"), "{e}");
}

#[test]
fn malformed_routes_toml_names_file_and_line() {
    let e = err_of("[[route]]\nname = \"Z\"\ncategory = \"Straight\"\npath = [\"12:-1\"\n");
    match &e {
        SimError::Toml { path, line, .. } => {
            assert_eq!(path, Path::new("routes/x.toml"));
            assert!(*line >= 4, "{e}");
        }
        other => panic!("expected Toml, got {other:?}"),
    }
    let e =
        err_of("[[route]]\nname = \"Z\"\ncategory = \"Straight\"\npath = [\"12:-1\"]\nspeed = 3\n");
    assert!(matches!(&e, SimError::Toml { line: 5, .. }), "{e}");
}

mod never_panics {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
        // Any route definition resolves or is a typed error; nothing panics.
        #[test]
        fn random_route_definitions(
            keys in proptest::collection::vec((0u32..20, -3i32..4), 0..5),
            start in proptest::num::f64::ANY,
            end in -10.0f64..400.0,
            part in 0usize..6,
            parts in 0usize..6,
        ) {
            let map = Map::default_map();
            let path: Vec<String> = keys.iter().map(|(r, l)| format!("\"{r}:{l}\"")).collect();
            let toml = format!(
                "[[route]]\nname = \"R\"\ncategory = \"Straight\"\npath = [{}]\nstart_m = {start:?}\nend_m = {end:?}\n\n[[route]]\nname = \"S\"\ncategory = \"One-Turn\"\nsection_of = \"R\"\npart = {part}\nparts = {parts}\n",
                path.join(", ")
            );
            if let Ok(rs) = RouteSet::from_str(&toml, Path::new("p.toml"), &map) {
                for r in rs.routes() {
                    prop_assert!(r.length_m().is_finite() && r.path.len() >= 2);
                }
            }
        }
    }
}
