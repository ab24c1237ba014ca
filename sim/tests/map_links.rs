//! Regression: OpenDRIVE successor links whose lanes do not meet. In Town02 the importer links
//! connector road 294 lane 1 to road 6 lane 1, which starts 42.7 m away (the file says 6:-1; a
//! zero-length first lane section confuses the link). A route through it jumps across the map,
//! and the reference driver leaves the road. The map now keeps only links whose lanes meet
//! within `sim::map::JOIN_M`.

#[test]
fn town02_connector_294_does_not_link_to_a_lane_42_m_away() {
    let map = sim::maps::load("town02").expect("Town02 from ../shared/maps");
    let lanes = map.lanes();
    let from: Vec<usize> = map.find_lanes("294", 1).collect();
    assert!(!from.is_empty(), "Town02 has connector 294 lane 1");
    for &f in &from {
        for &s in &lanes[f].successors {
            let gap = {
                let (p, q) = (lanes[f].points.last().unwrap(), lanes[s].points[0]);
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
            };
            assert!(
                gap <= 1.0,
                "294:1 links to {}:{} {gap:.1} m away",
                lanes[s].road,
                lanes[s].lane
            );
        }
    }
    // The links that do meet survive: most lanes of the town (all but sidewalks and
    // dead ends) still lead somewhere.
    let linked = lanes.iter().filter(|l| !l.successors.is_empty()).count();
    assert!(
        linked * 10 > lanes.len() * 8,
        "{linked} of {} lanes linked",
        lanes.len()
    );
}
