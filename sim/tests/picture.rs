//! Pictures: the map with its routes for the default map and Town07, and BEV
//! frames, as PNGs that decode.
mod common;

use std::path::Path;

use sim::picture::{category_rgb, draw_map, write_frame_png};
use sim::RouteCategory;

fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut rd = dec.read_info().unwrap();
    let mut buf = vec![0; rd.output_buffer_size()];
    let info = rd.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn has_colour(rgb: &[u8], c: [u8; 3]) -> usize {
    rgb.chunks(3).filter(|p| *p == c).count()
}

fn check_map_picture(map: &sim::Map) {
    let routes = common::routes(map);
    let (_d, out) = common::tmp("map.png");
    draw_map(map, &routes, &out).unwrap();
    let (w, h, rgb) = decode(&out);
    let r = map.raster();
    assert_eq!(w as usize, r.width / 2, "2 px per metre at 0.25 m cells");
    assert!(h as usize > r.height / 2);
    for c in [
        RouteCategory::FullRoute,
        RouteCategory::Straight,
        RouteCategory::OneTurn,
        RouteCategory::MultiTurn,
    ] {
        assert!(
            has_colour(&rgb, category_rgb(c)) > 100,
            "{c} drawn on {}",
            map.name()
        );
    }
    assert!(!out.with_extension("png.tmp").exists(), "no temp file left");
}

#[test]
fn default_map_picture_shows_every_category() {
    check_map_picture(&common::default_map());
}

#[test]
fn town07_picture_shows_every_category() {
    check_map_picture(&common::town07());
}

#[test]
fn frames_write_as_64x64_png() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let obs = common::env(&map).reset(routes.get("A").unwrap(), 0);
    let (_d, out) = common::tmp("frame.png");
    write_frame_png(&obs.frame, &out).unwrap();
    let (w, h, rgb) = decode(&out);
    assert_eq!((w, h), (64, 64));
    assert_eq!(&rgb[..], &obs.frame[..]);
}

#[test]
fn unwritable_picture_path_is_a_typed_error() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let err = draw_map(&map, &routes, Path::new("/nonexistent/dir/map.png")).unwrap_err();
    assert!(matches!(err, sim::SimError::Picture { .. }), "{err}");
    assert!(err.to_string().contains("/nonexistent/dir/map.png"));
}
