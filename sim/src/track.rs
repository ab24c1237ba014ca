//! A route's centreline as one polyline, and the projection of the car onto
//! it with a cursor: each query searches a few metres around the previous
//! answer, so the cost does not grow with the route or the map, and progress
//! cannot jump to a distant part of a route that passes near itself.

use crate::map::{dist, Map};

/// How far behind / ahead of the previous projection a query searches (m).
const SEARCH_BEHIND_M: f64 = 3.0;
const SEARCH_AHEAD_M: f64 = 8.0;

/// A polyline through the centres of a route's lanes, in travel direction.
#[derive(Debug, Clone)]
pub struct RoutePath {
    points: Vec<[f64; 2]>,
    tangents: Vec<[f64; 2]>,
    widths: Vec<f64>,
    /// Height of the lane's centreline at each point (m).
    heights: Vec<f64>,
    /// Whether the segment starting at each point lies in a junction.
    junction: Vec<bool>,
    /// Which road stretch each point belongs to (changes at each new road).
    group: Vec<u32>,
    cum: Vec<f64>,
}

/// The car's place relative to the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length along the route (m).
    pub s: f64,
    /// Signed lateral offset from the centreline (m), positive to the left.
    pub offset: f64,
    /// Road direction at `s` (rad).
    pub heading: f64,
    /// Lane width at `s` (m).
    pub width: f64,
    /// Whether `s` is inside a junction.
    pub in_junction: bool,
    /// Segment index; the hint for the next query.
    pub segment: usize,
}

impl RoutePath {
    /// Concatenates the lanes' centrelines (dropping the repeated joint points).
    pub fn from_lanes(map: &Map, lanes: &[usize]) -> RoutePath {
        let mut b = Builder::default();
        let mut prev_road: Option<&str> = None;
        let mut group = 0u32;
        for &li in lanes {
            let l = &map.lanes()[li];
            if prev_road.is_some_and(|r| r != l.road) {
                group += 1;
            }
            prev_road = Some(&l.road);
            for i in 0..l.points.len() {
                b.push(
                    l.points[i],
                    l.tangents[i],
                    l.widths[i],
                    l.heights.get(i).copied().unwrap_or(0.0),
                    l.in_junction,
                    group,
                );
            }
        }
        b.finish()
    }

    /// The part of the path between arc lengths `a` and `b`.
    pub fn slice(&self, a: f64, b: f64) -> RoutePath {
        let (a, b) = (a.clamp(0.0, self.length()), b.clamp(0.0, self.length()));
        let mut out = Builder::default();
        let push_at = |out: &mut Builder, s: f64| {
            let i = self.segment_at(s);
            let t = self.local_t(i, s);
            out.push(
                lerp2(self.points[i], self.points[i + 1], t),
                norm(lerp2(self.tangents[i], self.tangents[i + 1], t)),
                self.widths[i] + (self.widths[i + 1] - self.widths[i]) * t,
                self.heights[i] + (self.heights[i + 1] - self.heights[i]) * t,
                self.junction[i],
                self.group[i],
            );
        };
        push_at(&mut out, a);
        for i in 0..self.points.len() {
            if self.cum[i] > a && self.cum[i] < b {
                out.push(
                    self.points[i],
                    self.tangents[i],
                    self.widths[i],
                    self.heights[i],
                    self.junction[i],
                    self.group[i],
                );
            }
        }
        push_at(&mut out, b);
        out.finish()
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether it has no points (never, for a resolved route).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Point `i`.
    pub fn point(&self, i: usize) -> [f64; 2] {
        self.points[i]
    }

    /// Unit tangent at point `i`.
    pub fn tangent(&self, i: usize) -> [f64; 2] {
        self.tangents[i]
    }

    /// Every point.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Point at arc length `s` (clamped).
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        let i = self.segment_at(s);
        lerp2(self.points[i], self.points[i + 1], self.local_t(i, s))
    }

    /// The narrowest the lane gets anywhere on the path (m).
    pub fn min_width(&self) -> f64 {
        self.widths.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// Height of the road (m) at arc length `s` (clamped): where a car on
    /// the route is, for the levels of an overpass.
    pub fn height_at(&self, s: f64) -> f64 {
        let i = self.segment_at(s);
        let t = self.local_t(i, s);
        self.heights[i] + (self.heights[i + 1] - self.heights[i]) * t
    }

    /// Heading (rad) at arc length `s` (clamped).
    pub fn heading_at(&self, s: f64) -> f64 {
        let i = self.segment_at(s);
        let t = lerp2(self.tangents[i], self.tangents[i + 1], self.local_t(i, s));
        crate::math::atan2(t[1], t[0])
    }

    /// Stretches of one road whose heading changes by more than 45 degrees.
    pub fn turns(&self) -> usize {
        let mut turns = 0;
        let mut start = 0;
        for i in 1..=self.points.len() {
            if i == self.points.len() || self.group[i] != self.group[start] {
                let h0 = crate::math::atan2(self.tangents[start][1], self.tangents[start][0]);
                let h1 = crate::math::atan2(self.tangents[i - 1][1], self.tangents[i - 1][0]);
                if wrap(h1 - h0).abs() > std::f64::consts::FRAC_PI_4 {
                    turns += 1;
                }
                start = i;
            }
        }
        turns
    }

    /// The stretches of the path inside junctions, as arc-length intervals
    /// `(s_in, s_out)` in driving order (a segment counts from the point
    /// that starts it).
    pub fn junction_spans(&self) -> Vec<(f64, f64)> {
        let mut spans = Vec::new();
        let mut start: Option<usize> = None;
        for i in 0..self.points.len() {
            // The last point starts no segment: it closes whatever is open.
            let inside = i + 1 < self.points.len() && self.junction[i];
            match (start, inside) {
                (None, true) => start = Some(i),
                (Some(a), false) => {
                    spans.push((self.cum[a], self.cum[i]));
                    start = None;
                }
                _ => {}
            }
        }
        spans
    }

    /// The largest angle between the heading anywhere on the path and its
    /// heading at the start (rad): small for a straight route, even a long one.
    pub fn max_heading_deviation(&self) -> f64 {
        let h0 = crate::math::atan2(self.tangents[0][1], self.tangents[0][0]);
        self.tangents
            .iter()
            .map(|t| wrap(crate::math::atan2(t[1], t[0]) - h0).abs())
            .fold(0.0, f64::max)
    }

    /// Calls `f` with points every `step` metres from `s` for `ahead` metres,
    /// walking from segment `hint` (no search).
    pub fn walk(&self, hint: usize, s: f64, ahead: f64, step: f64, mut f: impl FnMut([f64; 2])) {
        self.walk_with(hint, s, ahead, step, |p, _, _| f(p));
    }

    /// Like [`RoutePath::walk`], also handing `f` the unit tangent and the
    /// lane width at each sample.
    pub fn walk_with(
        &self,
        hint: usize,
        s: f64,
        ahead: f64,
        step: f64,
        mut f: impl FnMut([f64; 2], [f64; 2], f64),
    ) {
        let mut i = hint.min(self.points.len() - 2);
        let end = (s + ahead).min(self.length());
        let mut at = s.max(0.0);
        while at <= end {
            while i + 2 < self.points.len() && self.cum[i + 1] < at {
                i += 1;
            }
            let t = self.local_t(i, at);
            f(
                lerp2(self.points[i], self.points[i + 1], t),
                norm(lerp2(self.tangents[i], self.tangents[i + 1], t)),
                self.widths[i] + (self.widths[i + 1] - self.widths[i]) * t,
            );
            at += step;
        }
    }

    /// Projects `p` onto the segments within a few metres of segment `hint`
    /// (the cursor).
    pub fn project_near(&self, p: [f64; 2], hint: usize) -> Projection {
        let hint = hint.min(self.points.len() - 2);
        let s0 = self.cum[hint];
        let mut lo = hint;
        while lo > 0 && self.cum[lo] > s0 - SEARCH_BEHIND_M {
            lo -= 1;
        }
        let mut hi = hint;
        while hi + 2 < self.points.len() && self.cum[hi + 1] < s0 + SEARCH_AHEAD_M {
            hi += 1;
        }
        self.project_range(p, lo, hi)
    }

    /// Projects `p` onto the whole path (the reference the cursor is tested against).
    pub fn project_global(&self, p: [f64; 2]) -> Projection {
        self.project_range(p, 0, self.points.len() - 2)
    }

    fn project_range(&self, p: [f64; 2], lo: usize, hi: usize) -> Projection {
        let mut best = (f64::INFINITY, lo, 0.0);
        for i in lo..=hi {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            if l2 <= 1e-12 {
                continue;
            }
            let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0);
            let c = [a[0] + ab[0] * t, a[1] + ab[1] * t];
            let d2 = (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
            if d2 < best.0 {
                best = (d2, i, t);
            }
        }
        let (_, i, t) = best;
        let (a, b) = (self.points[i], self.points[i + 1]);
        let c = lerp2(a, b, t);
        let tan = norm(lerp2(self.tangents[i], self.tangents[i + 1], t));
        // Sign from the segment direction, magnitude from the distance.
        let seg = norm([b[0] - a[0], b[1] - a[1]]);
        let side = seg[0] * (p[1] - c[1]) - seg[1] * (p[0] - c[0]);
        let offset = dist(p, c).copysign(side);
        Projection {
            s: self.cum[i] + t * (self.cum[i + 1] - self.cum[i]),
            offset,
            heading: crate::math::atan2(tan[1], tan[0]),
            width: self.widths[i] + (self.widths[i + 1] - self.widths[i]) * t,
            in_junction: self.junction[i],
            segment: i,
        }
    }

    fn segment_at(&self, s: f64) -> usize {
        self.cum
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(self.points.len() - 2)
    }

    fn local_t(&self, i: usize, s: f64) -> f64 {
        let l = self.cum[i + 1] - self.cum[i];
        if l > 1e-12 {
            ((s - self.cum[i]) / l).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

#[derive(Default)]
struct Builder {
    p: RoutePathParts,
}

#[derive(Default)]
struct RoutePathParts {
    points: Vec<[f64; 2]>,
    tangents: Vec<[f64; 2]>,
    widths: Vec<f64>,
    heights: Vec<f64>,
    junction: Vec<bool>,
    group: Vec<u32>,
}

impl Builder {
    fn push(&mut self, pt: [f64; 2], tan: [f64; 2], w: f64, z: f64, junction: bool, group: u32) {
        // Consecutive lanes share their joint point; keep one. The segment starting there
        // belongs to the new lane, so the point takes its junction flag and road group.
        if let Some(&last) = self.p.points.last() {
            if dist(last, pt) < 1e-3 {
                *self.p.junction.last_mut().expect("parallel to points") = junction;
                *self.p.group.last_mut().expect("parallel to points") = group;
                return;
            }
        }
        self.p.points.push(pt);
        self.p.tangents.push(tan);
        self.p.widths.push(w);
        self.p.heights.push(z);
        self.p.junction.push(junction);
        self.p.group.push(group);
    }

    fn finish(mut self) -> RoutePath {
        if self.p.points.len() == 1 {
            // A degenerate slice: give it a second point so every query has a segment.
            let (p, t) = (self.p.points[0], self.p.tangents[0]);
            self.p.points.push([p[0] + t[0] * 1e-3, p[1] + t[1] * 1e-3]);
            self.p.tangents.push(t);
            self.p.widths.push(self.p.widths[0]);
            self.p.heights.push(self.p.heights[0]);
            self.p.junction.push(self.p.junction[0]);
            self.p.group.push(self.p.group[0]);
        }
        let mut cum = Vec::with_capacity(self.p.points.len());
        let mut acc = 0.0;
        for (i, p) in self.p.points.iter().enumerate() {
            if i > 0 {
                acc += dist(self.p.points[i - 1], *p);
            }
            cum.push(acc);
        }
        RoutePath {
            points: self.p.points,
            tangents: self.p.tangents,
            widths: self.p.widths,
            heights: self.p.heights,
            junction: self.p.junction,
            group: self.p.group,
            cum,
        }
    }
}

fn lerp2(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

fn norm(v: [f64; 2]) -> [f64; 2] {
    let l = (v[0] * v[0] + v[1] * v[1]).sqrt();
    if l > 1e-12 {
        [v[0] / l, v[1] / l]
    } else {
        [1.0, 0.0]
    }
}

/// Wraps an angle into (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> RoutePath {
        let mut b = Builder::default();
        for i in 0..=10 {
            b.push([f64::from(i) * 10.0, 0.0], [1.0, 0.0], 3.5, 0.0, false, 0);
        }
        b.finish()
    }

    #[test]
    fn projection_offset_sign_and_slices() {
        let p = line();
        assert_eq!(p.length(), 100.0);
        let q = p.project_near([25.0, 1.0], 2);
        assert!(
            (q.s - 25.0).abs() < 1e-9 && (q.offset - 1.0).abs() < 1e-9,
            "left is positive: {q:?}"
        );
        assert!((p.project_global([25.0, -2.0]).offset + 2.0).abs() < 1e-9);
        let s = p.slice(15.0, 42.0);
        assert!((s.length() - 27.0).abs() < 1e-9);
        assert_eq!(s.point(0), [15.0, 0.0]);
        assert_eq!(s.point_at(100.0), [42.0, 0.0]);
    }

    #[test]
    fn cursor_does_not_jump_to_a_distant_part() {
        // From the start, a point near the far end is out of the cursor's window.
        let p = line();
        let q = p.project_near([95.0, 0.0], 0);
        assert!(q.s < 20.0, "{q:?}");
        assert!((p.project_global([95.0, 0.0]).s - 95.0).abs() < 1e-9);
    }

    #[test]
    fn wrap_is_into_minus_pi_pi() {
        use std::f64::consts::PI;
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap(0.5), 0.5);
    }
}
