//! Binary-mask image operations for the area of change: 3×3 morphology, connected
//! components, the convex hull of a pixel set and its minimum-area bounding rectangle.

/// A binary mask over the image, one byte a pixel (0 or 1).
#[derive(Debug, Clone)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl Mask {
    pub fn new(width: usize, height: usize) -> Self {
        Mask {
            width,
            height,
            data: vec![0; width * height],
        }
    }

    #[inline]
    pub fn get(&self, u: usize, v: usize) -> bool {
        self.data[v * self.width + u] != 0
    }

    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b != 0).count()
    }

    /// 3×3 erosion (`grow = false`) or dilation (`grow = true`), separable; pixels outside
    /// the image count as background.
    pub fn morph(&self, grow: bool) -> Mask {
        let (w, h) = (self.width, self.height);
        let mut tmp = vec![0u8; w * h];
        let op = |a: u8, b: u8| if grow { a | b } else { a & b };
        for v in 0..h {
            let row = &self.data[v * w..(v + 1) * w];
            let out = &mut tmp[v * w..(v + 1) * w];
            for u in 0..w {
                let l = if u > 0 { row[u - 1] } else { 0 };
                let r = if u + 1 < w { row[u + 1] } else { 0 };
                out[u] = op(op(l, row[u]), r);
            }
        }
        let mut res = Mask::new(w, h);
        for v in 0..h {
            for u in 0..w {
                let up = if v > 0 { tmp[(v - 1) * w + u] } else { 0 };
                let dn = if v + 1 < h { tmp[(v + 1) * w + u] } else { 0 };
                res.data[v * w + u] = op(op(up, tmp[v * w + u]), dn);
            }
        }
        res
    }

    /// Dilation by a (2r+1)×(2r+1) square, by running counts along rows then columns:
    /// linear in the image whatever `r`.
    pub fn dilate_square(&self, r: usize) -> Mask {
        let (w, h) = (self.width, self.height);
        let mut tmp = vec![0u8; w * h];
        for v in 0..h {
            let row = &self.data[v * w..(v + 1) * w];
            let out = &mut tmp[v * w..(v + 1) * w];
            // Set pixels in the window [u - r, u + r], kept as the window slides.
            let mut n: usize = row[..r.min(w)].iter().map(|&b| b as usize).sum();
            for u in 0..w {
                if u + r < w {
                    n += row[u + r] as usize;
                }
                if u > r {
                    n -= row[u - r - 1] as usize;
                }
                out[u] = (n > 0) as u8;
            }
        }
        let mut res = Mask::new(w, h);
        let mut n = vec![0usize; w];
        for v in 0..r.min(h) {
            for (c, &b) in n.iter_mut().zip(&tmp[v * w..(v + 1) * w]) {
                *c += b as usize;
            }
        }
        for v in 0..h {
            if v + r < h {
                for (c, &b) in n.iter_mut().zip(&tmp[(v + r) * w..(v + r + 1) * w]) {
                    *c += b as usize;
                }
            }
            if v > r {
                for (c, &b) in n.iter_mut().zip(&tmp[(v - r - 1) * w..(v - r) * w]) {
                    *c -= b as usize;
                }
            }
            for (o, &c) in res.data[v * w..(v + 1) * w].iter_mut().zip(&n) {
                *o = (c > 0) as u8;
            }
        }
        res
    }

    /// Closing: small gaps shut. No opening: the change around a part stacked on one of
    /// the same colour can be a ring a pixel or two wide, which an opening would erase;
    /// speckle is left to the components' minimum area.
    pub fn clean(&self) -> Mask {
        self.morph(true).morph(false)
    }
}

/// A connected component (8-connectivity).
#[derive(Debug, Clone)]
pub struct Component {
    /// Pixel indices (v·width + u).
    pub pixels: Vec<u32>,
    pub u0: usize,
    pub v0: usize,
    pub u1: usize,
    pub v1: usize,
}

impl Component {
    pub fn area(&self) -> usize {
        self.pixels.len()
    }
    /// Gap in pixels between two bounding boxes (0 when they touch or overlap).
    pub fn gap(&self, o: &Component) -> usize {
        let du =
            o.u0.saturating_sub(self.u1)
                .max(self.u0.saturating_sub(o.u1));
        let dv =
            o.v0.saturating_sub(self.v1)
                .max(self.v0.saturating_sub(o.v1));
        du.max(dv)
    }
}

/// Components of at least `min_area` pixels, largest first.
pub fn components(mask: &Mask, min_area: usize) -> Vec<Component> {
    let (w, h) = (mask.width, mask.height);
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if mask.data[start] == 0 || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut c = Component {
            pixels: Vec::new(),
            u0: usize::MAX,
            v0: usize::MAX,
            u1: 0,
            v1: 0,
        };
        while let Some(i) = stack.pop() {
            let (u, v) = (i % w, i / w);
            c.pixels.push(i as u32);
            c.u0 = c.u0.min(u);
            c.v0 = c.v0.min(v);
            c.u1 = c.u1.max(u + 1);
            c.v1 = c.v1.max(v + 1);
            for dv in -1i64..=1 {
                for du in -1i64..=1 {
                    let (nu, nv) = (u as i64 + du, v as i64 + dv);
                    if nu < 0 || nv < 0 || nu >= w as i64 || nv >= h as i64 {
                        continue;
                    }
                    let j = nv as usize * w + nu as usize;
                    if mask.data[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if c.area() >= min_area {
            out.push(c);
        }
    }
    out.sort_by_key(|c| std::cmp::Reverse(c.area()));
    out
}

/// The set pixels of `mask` grouped by proximity: fragments less than `2r + 2` pixels
/// apart (in the larger of the two axes) fall into one group, however small each is. A
/// part's outline can change by a ring of isolated pixels (one stacked exactly on another
/// of its colour), which no single component holds. Groups of at least `min_area` set
/// pixels, largest first.
pub fn proximity_groups(mask: &Mask, r: usize, min_area: usize) -> Vec<Component> {
    let (w, h) = (mask.width, mask.height);
    // Work on the box around the set pixels only: the change is usually small.
    let (mut u0, mut v0, mut u1, mut v1) = (w, h, 0, 0);
    for (v, row) in mask.data.chunks_exact(w.max(1)).enumerate() {
        if let Some(a) = row.iter().position(|&b| b != 0) {
            let b = row.iter().rposition(|&b| b != 0).unwrap_or(a);
            u0 = u0.min(a);
            u1 = u1.max(b + 1);
            v0 = v0.min(v);
            v1 = v1.max(v + 1);
        }
    }
    if u0 >= u1 {
        return Vec::new();
    }
    let (u0, v0) = (u0.saturating_sub(r), v0.saturating_sub(r));
    let (u1, v1) = ((u1 + r).min(w), (v1 + r).min(h));
    let bw = u1 - u0;
    let mut crop = Mask::new(bw, v1 - v0);
    for v in v0..v1 {
        crop.data[(v - v0) * bw..(v - v0 + 1) * bw]
            .copy_from_slice(&mask.data[v * w + u0..v * w + u1]);
    }
    let near = crop.dilate_square(r);
    // Label the dilated box; each label collects the set pixels of `mask` under it.
    let mut label = vec![u32::MAX; near.data.len()];
    let mut groups: Vec<Component> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..near.data.len() {
        if near.data[start] == 0 || label[start] != u32::MAX {
            continue;
        }
        let id = groups.len() as u32;
        groups.push(Component {
            pixels: Vec::new(),
            u0: usize::MAX,
            v0: usize::MAX,
            u1: 0,
            v1: 0,
        });
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (cu, cv) = (i % bw, i / bw);
            if crop.data[i] != 0 {
                let (u, v) = (cu + u0, cv + v0);
                let g = &mut groups[id as usize];
                g.pixels.push((v * w + u) as u32);
                g.u0 = g.u0.min(u);
                g.v0 = g.v0.min(v);
                g.u1 = g.u1.max(u + 1);
                g.v1 = g.v1.max(v + 1);
            }
            // 8-connectivity: squares touching at a corner hold pixels 2r + 1 apart.
            for nv in cv.saturating_sub(1)..(cv + 2).min(crop.height) {
                for nu in cu.saturating_sub(1)..(cu + 2).min(bw) {
                    let j = nv * bw + nu;
                    if near.data[j] != 0 && label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
    }
    groups.retain(|g| g.area() >= min_area);
    for g in &mut groups {
        g.pixels.sort_unstable();
    }
    groups.sort_by_key(|g| std::cmp::Reverse(g.area()));
    groups
}

/// Convex hull (counter-clockwise, no collinear points) by the monotone chain.
pub fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: &[f64; 2], a: &[f64; 2], b: &[f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for p in pts.iter() {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    let lower = hull.len() + 1;
    for p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    hull.pop();
    hull
}

/// Indices (v · width + u) of the pixels whose centres lie inside a convex image polygon
/// (counter-clockwise, as `convex_hull` gives it); none for fewer than three corners.
pub fn pixels_in_convex(hull: &[[f64; 2]], width: usize, height: usize) -> Vec<u32> {
    if hull.len() < 3 {
        return Vec::new();
    }
    let (mut u0, mut u1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in hull {
        u0 = u0.min(p[0]);
        u1 = u1.max(p[0]);
        v0 = v0.min(p[1]);
        v1 = v1.max(p[1]);
    }
    let (u0, u1) = (
        u0.max(0.0) as usize,
        (u1.ceil().max(0.0) as usize).min(width),
    );
    let (v0, v1) = (
        v0.max(0.0) as usize,
        (v1.ceil().max(0.0) as usize).min(height),
    );
    let mut out = Vec::new();
    for v in v0..v1 {
        for u in u0..u1 {
            let (x, y) = (u as f64, v as f64);
            let inside = (0..hull.len()).all(|i| {
                let a = hull[i];
                let b = hull[(i + 1) % hull.len()];
                (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) >= 0.0
            });
            if inside {
                out.push((v * width + u) as u32);
            }
        }
    }
    out
}

/// Outline points of a pixel set: the outer corners of each row's extreme pixels, so that
/// the hull bounds the pixels' area rather than their centres.
pub fn outline_points(pixels: &[u32], width: usize) -> Vec<[f64; 2]> {
    let mut rows: std::collections::BTreeMap<usize, (usize, usize)> = Default::default();
    for &i in pixels {
        let (u, v) = (i as usize % width, i as usize / width);
        let e = rows.entry(v).or_insert((u, u));
        e.0 = e.0.min(u);
        e.1 = e.1.max(u);
    }
    let mut pts = Vec::with_capacity(rows.len() * 4);
    for (v, (a, b)) in rows {
        let (v, a, b) = (v as f64, a as f64, b as f64);
        pts.extend([
            [a - 0.5, v - 0.5],
            [a - 0.5, v + 0.5],
            [b + 0.5, v - 0.5],
            [b + 0.5, v + 0.5],
        ]);
    }
    pts
}

/// A rectangle: centre, direction of its long side (radians), long and short side lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub center: [f64; 2],
    pub angle: f64,
    pub long: f64,
    pub short: f64,
}

/// The minimum-area rectangle around a convex polygon (one of its sides lies on a hull edge).
pub fn min_area_rect(hull: &[[f64; 2]]) -> Option<Rect> {
    if hull.len() < 3 {
        return None;
    }
    let mut best: Option<(f64, Rect)> = None;
    for i in 0..hull.len() {
        let a = hull[i];
        let b = hull[(i + 1) % hull.len()];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-12 {
            continue;
        }
        let (ex, ey) = (dx / len, dy / len);
        let (mut lo0, mut hi0, mut lo1, mut hi1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in hull {
            let s = p[0] * ex + p[1] * ey;
            let t = -p[0] * ey + p[1] * ex;
            lo0 = lo0.min(s);
            hi0 = hi0.max(s);
            lo1 = lo1.min(t);
            hi1 = hi1.max(t);
        }
        let (w0, w1) = (hi0 - lo0, hi1 - lo1);
        let area = w0 * w1;
        if best.as_ref().is_none_or(|(ba, _)| area < *ba) {
            let (cs, ct) = ((lo0 + hi0) / 2.0, (lo1 + hi1) / 2.0);
            let center = [cs * ex - ct * ey, cs * ey + ct * ex];
            let (angle, long, short) = if w0 >= w1 {
                (ey.atan2(ex), w0, w1)
            } else {
                (ex.atan2(-ey), w1, w0)
            };
            best = Some((
                area,
                Rect {
                    center,
                    angle,
                    long,
                    short,
                },
            ));
        }
    }
    best.map(|(_, r)| r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_area_rect_of_a_rotated_rectangle() {
        let (c, s) = (0.5f64.cos(), 0.5f64.sin());
        let corners: Vec<[f64; 2]> = [[-20.0, -5.0], [20.0, -5.0], [20.0, 5.0], [-20.0, 5.0]]
            .iter()
            .map(|p| [3.0 + c * p[0] - s * p[1], -2.0 + s * p[0] + c * p[1]])
            .collect();
        let r = min_area_rect(&convex_hull(corners)).unwrap();
        assert!((r.long - 40.0).abs() < 1e-9 && (r.short - 10.0).abs() < 1e-9);
        assert!((r.center[0] - 3.0).abs() < 1e-9 && (r.center[1] + 2.0).abs() < 1e-9);
        let d = (r.angle - 0.5).rem_euclid(std::f64::consts::PI);
        assert!(
            d < 1e-9 || (std::f64::consts::PI - d) < 1e-9,
            "angle {}",
            r.angle
        );
    }

    #[test]
    fn the_pixels_in_a_convex_hull_are_those_of_the_pixel_set_it_bounds() {
        // A diamond of pixels, partly over the image's left edge: its hull (from the
        // outline's corners) holds every pixel of it and none beyond.
        let (w, h) = (20usize, 12usize);
        let set: Vec<u32> = (0..h as i32)
            .flat_map(|v| (0..w as i32).map(move |u| (u, v)))
            .filter(|&(u, v)| (u - 2).abs() + (v - 6).abs() <= 4)
            .map(|(u, v)| (v as usize * w + u as usize) as u32)
            .collect();
        let hull = convex_hull(outline_points(&set, w));
        let inside = pixels_in_convex(&hull, w, h);
        assert!(set.iter().all(|p| inside.contains(p)), "{inside:?}");
        // The outline's corners bound the pixels' squares, so a pixel beside a slanted
        // edge may come in: no more than one a row.
        assert!(
            inside.len() <= set.len() + h,
            "{} of {}",
            inside.len(),
            set.len()
        );
        assert!(pixels_in_convex(&hull[..2], w, h).is_empty());
    }

    #[test]
    fn square_dilation_matches_repeated_3x3() {
        let mut m = Mask::new(23, 17);
        for i in [0usize, 5, 60, 61, 200, 388, 390] {
            m.data[i] = 1;
        }
        let mut slow = m.clone();
        for _ in 0..3 {
            slow = slow.morph(true);
        }
        assert_eq!(m.dilate_square(3).data, slow.data);
        assert_eq!(m.dilate_square(0).data, m.data);
    }

    #[test]
    fn proximity_groups_gather_a_broken_ring_and_leave_far_specks_apart() {
        // A ring of isolated pixels (every third one of a circle) and one speck far off.
        let mut m = Mask::new(80, 60);
        for k in 0..60 {
            if k % 3 == 0 {
                let a = k as f64 * std::f64::consts::TAU / 60.0;
                let (u, v) = (30.0 + 15.0 * a.cos(), 30.0 + 15.0 * a.sin());
                m.data[v.round() as usize * 80 + u.round() as usize] = 1;
            }
        }
        m.data[5 * 80 + 75] = 1;
        assert!(components(&m, 2).is_empty(), "no component holds the ring");
        let g = proximity_groups(&m, 3, 1);
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].area(), 20);
        assert_eq!((g[0].u0, g[0].u1, g[0].v0, g[0].v1), (15, 46, 15, 46));
        assert_eq!(g[1].pixels, vec![5 * 80 + 75]);
        assert_eq!(proximity_groups(&m, 3, 5).len(), 1);
        assert!(proximity_groups(&Mask::new(8, 8), 3, 1).is_empty());
        let mut corner = Mask::new(8, 8);
        corner.data[63] = 1;
        corner.data[0] = 1;
        let g = proximity_groups(&corner, 2, 1);
        assert_eq!(g.len(), 2);
        assert_eq!(proximity_groups(&corner, 3, 1)[0].pixels, vec![0, 63]);
    }

    #[test]
    fn components_split_and_sort() {
        let mut m = Mask::new(10, 5);
        for u in 0..3 {
            m.data[u] = 1;
        }
        for u in 6..10 {
            m.data[4 * 10 + u] = 1;
            m.data[3 * 10 + u] = 1;
        }
        let cs = components(&m, 1);
        assert_eq!(cs.len(), 2);
        assert_eq!(cs[0].area(), 8);
        assert_eq!(cs[1].area(), 3);
    }
}
