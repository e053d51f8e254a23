//! Chainage: horizontal distance along a path from its start (contract section 3:
//! `station_m` is chainage along the reference epoch's corrected, smoothed
//! trajectory). Points along the path by chainage, and the chainage of a point.

/// A path's vertices with their cumulative horizontal length.
#[derive(Debug, Clone)]
pub struct Chainage {
    xyz: Vec<[f64; 3]>,
    cum: Vec<f64>,
}

impl Chainage {
    pub fn new(path: &[[f64; 3]]) -> Chainage {
        let mut cum = vec![0.0; path.len()];
        for i in 1..path.len() {
            cum[i] = cum[i - 1] + (path[i][0] - path[i - 1][0]).hypot(path[i][1] - path[i - 1][1]);
        }
        Chainage { xyz: path.to_vec(), cum }
    }

    /// Total horizontal length (m).
    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }

    /// Chainage of each vertex.
    pub fn stations(&self) -> &[f64] {
        &self.cum
    }

    /// The path's vertices.
    pub fn vertices(&self) -> &[[f64; 3]] {
        &self.xyz
    }

    /// The point of the path at chainage `s` (clamped to the path), interpolated linearly.
    pub fn at(&self, s: f64) -> [f64; 3] {
        let n = self.xyz.len();
        if n == 0 {
            return [f64::NAN; 3];
        }
        if n == 1 || s <= 0.0 {
            return self.xyz[0];
        }
        if s >= self.length() {
            return self.xyz[n - 1];
        }
        let i = self.cum.partition_point(|&c| c <= s).clamp(1, n - 1);
        let (a, b) = (self.xyz[i - 1], self.xyz[i]);
        let span = self.cum[i] - self.cum[i - 1];
        let f = if span > 0.0 { (s - self.cum[i - 1]) / span } else { 0.0 };
        std::array::from_fn(|k| a[k] + f * (b[k] - a[k]))
    }

    /// Horizontal unit direction of travel at chainage `s`, over a chord of `± half_m`.
    pub fn direction(&self, s: f64, half_m: f64) -> [f64; 2] {
        let (a, b) = (self.at(s - half_m), self.at(s + half_m));
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy);
        if l > 0.0 { [dx / l, dy / l] } else { [1.0, 0.0] }
    }

    /// (x, y) against segment `i`: squared distance, chainage of the foot, and the
    /// side (+1 left of travel, −1 right).
    fn on_segment(&self, i: usize, x: f64, y: f64) -> (f64, f64, f64) {
        let (a, b) = (self.xyz[i], self.xyz[i + 1]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 { (((x - a[0]) * dx + (y - a[1]) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
        let d2 = (x - a[0] - t * dx).powi(2) + (y - a[1] - t * dy).powi(2);
        let side = if dx * (y - a[1]) - dy * (x - a[0]) >= 0.0 { 1.0 } else { -1.0 };
        (d2, self.cum[i] + t * l2.sqrt(), side)
    }

    /// Chainage of the point of the path nearest to (x, y), and its horizontal distance.
    pub fn locate(&self, x: f64, y: f64) -> (f64, f64) {
        let mut best = (f64::MAX, 0.0);
        for i in 0..self.xyz.len().saturating_sub(1) {
            let (d, s, _) = self.on_segment(i, x, y);
            if d < best.0 {
                best = (d, s);
            }
        }
        if self.xyz.len() == 1 {
            best = ((x - self.xyz[0][0]).powi(2) + (y - self.xyz[0][1]).powi(2), 0.0);
        }
        (best.1, best.0.sqrt())
    }

    /// Chainage of the point of the path nearest to (x, y).
    pub fn station_of(&self, x: f64, y: f64) -> f64 {
        self.locate(x, y).0
    }
}

/// Fast chainage of many points: the nearest vertex by a k-d tree, then the segments
/// on either side of it. Also gives the signed offset (positive left of travel).
pub struct Locator<'a> {
    path: &'a Chainage,
    tree: kiddo::ImmutableKdTree<f64, 2>,
}

impl<'a> Locator<'a> {
    pub fn new(path: &'a Chainage) -> Locator<'a> {
        let xy: Vec<[f64; 2]> = path.xyz.iter().map(|p| [p[0], p[1]]).collect();
        Locator { path, tree: kiddo::ImmutableKdTree::new_from_slice(&xy).expect("a path has vertices") }
    }

    /// `(chainage, signed offset)` of (x, y).
    pub fn locate(&self, x: f64, y: f64) -> (f64, f64) {
        let p = self.path;
        let n = p.xyz.len();
        let v = self.tree.query(&[x, y]).nearest_one::<kiddo::SquaredEuclidean<f64>>().execute().item as usize;
        let mut best = (f64::MAX, 0.0, 0.0);
        for i in [v.saturating_sub(1), v] {
            if i + 1 >= n {
                continue;
            }
            let (d2, s, side) = p.on_segment(i, x, y);
            if d2 < best.0 {
                best = (d2, s, side * d2.sqrt());
            }
        }
        if n == 1 {
            return (0.0, (x - p.xyz[0][0]).hypot(y - p.xyz[0][1]));
        }
        (best.1, best.2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_and_stations_invert() {
        let c = Chainage::new(&[[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [3.0, 10.0, 2.0]]);
        assert_eq!(c.length(), 11.0);
        let p = c.at(8.0);
        assert!((p[0] - 3.0).abs() < 1e-12 && (p[1] - 7.0).abs() < 1e-12 && (p[2] - 1.5).abs() < 1e-12);
        assert!((c.station_of(5.0, 7.0) - 8.0).abs() < 1e-12);
        assert_eq!(c.locate(5.0, 7.0).1, 2.0);
        assert_eq!(c.at(-1.0), [0.0, 0.0, 0.0]);
        assert_eq!(c.direction(9.0, 0.5), [0.0, 1.0]);
        let l = Locator::new(&c);
        assert_eq!(l.locate(5.0, 7.0), (8.0, -2.0));
        assert_eq!(l.locate(1.0, 7.0), (8.0, 2.0));
    }
}
