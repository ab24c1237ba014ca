//! Lists the junction passes of every route of a map (turn, heading change,
//! where): `cargo run -p sim --release --example junctions -- town07`.
fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "default".into());
    let map = match sim::maps::load(&name) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let set = match sim::RouteSet::default_for(&map) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    for r in set.routes() {
        let js = r.junctions();
        let desc: Vec<String> = js
            .iter()
            .map(|j| format!("{}@{:.0}m({:+.0})", j.turn, j.s_in, j.heading_change_deg))
            .collect();
        println!(
            "{:>3} {:<16} {:6.0} m  {}",
            r.name,
            r.category.name(),
            r.length_m(),
            desc.join(" ")
        );
    }
}
