//! Routes: both shipped route files resolve on their maps with the paper's
//! structure (A, B1..B4, four Straight, four One-Turn, two Multi-Turn), and a
//! route that cannot be resolved is an error naming it.
mod common;

use std::collections::BTreeSet;
use std::path::Path;

use sim::{Map, RouteCategory, RouteSet, SimError};

fn check_structure(map: &Map, routes: &RouteSet, road_disjoint: bool) {
    let names: Vec<&str> = routes.routes().iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        ["A", "B1", "B2", "B3", "B4", "D", "E", "G", "H", "I", "J", "K", "L", "C", "F"]
    );
    let a = routes.get("A").unwrap();
    assert_eq!(a.category, RouteCategory::FullRoute);
    assert!(
        (700.0..=800.0).contains(&a.length_m()),
        "A is {} m",
        a.length_m()
    );
    assert!(a.turns() >= 2, "A has straights and turns");
    // B1..B4 are consecutive quarters of A.
    let mut s = 0.0;
    for b in ["B1", "B2", "B3", "B4"] {
        let r = routes.get(b).unwrap();
        assert_eq!(r.category, RouteCategory::TrainingSection);
        let start = a.path.point_at(s);
        assert!(
            (r.path.point(0)[0] - start[0]).abs() < 1e-6
                && (r.path.point(0)[1] - start[1]).abs() < 1e-6
        );
        s += r.length_m();
    }
    assert!((s - a.length_m()).abs() < 1e-6);
    let a_roads: BTreeSet<&str> = a
        .lanes
        .iter()
        .map(|&l| map.lanes()[l].road.as_str())
        .collect();
    for r in routes
        .routes()
        .iter()
        .filter(|r| r.name.len() == 1 && r.name != "A")
    {
        match r.category {
            RouteCategory::Straight => {
                assert_eq!(r.turns(), 0, "{}", r.name);
                assert!(
                    r.max_heading_deviation_deg() < 30.0,
                    "{} bends {}",
                    r.name,
                    r.max_heading_deviation_deg()
                );
            }
            RouteCategory::OneTurn => assert_eq!(r.turns(), 1, "{}", r.name),
            RouteCategory::MultiTurn => assert!(r.turns() >= 2, "{}", r.name),
            c => panic!("{} has category {c}", r.name),
        }
        assert!(r.length_m() > 50.0, "{} is {} m", r.name, r.length_m());
        for &l in &r.lanes {
            assert!(!a.lanes.contains(&l), "{} shares lane {l} with A", r.name);
            if road_disjoint {
                let road = map.lanes()[l].road.as_str();
                assert!(!a_roads.contains(road), "{} uses road {road} of A", r.name);
            }
        }
    }
    let count = |c| routes.routes().iter().filter(|r| r.category == c).count();
    assert_eq!(count(RouteCategory::Straight), 4);
    assert_eq!(count(RouteCategory::OneTurn), 4);
    assert_eq!(count(RouteCategory::MultiTurn), 2);
}

#[test]
fn default_routes_have_the_papers_structure() {
    let m = common::default_map();
    let r = common::routes(&m);
    // The default map is small: test routes share no lane with A (they drive
    // the loop the other way), but may use its roads.
    check_structure(&m, &r, false);
}

#[test]
fn town07_routes_have_the_papers_structure() {
    let m = common::town07();
    let r = common::routes(&m);
    check_structure(&m, &r, true);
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
