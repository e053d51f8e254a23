//! The true gully: a surface model from which survey points are sampled and
//! against which every stage is tested.
//!
//! The channel is a meandering centreline climbing along its chainage `s`; at
//! each `s` the cross section is a polyline in channel coordinates (`n` across,
//! left positive; `z` above the bed): a flat bed of half-width `w`, walls at
//! angle `α` up to height `H`, then hillslope. Where an undercut reach is, the
//! wall foot is recessed by a notch (an overhang above it: bank erosion). On top
//! of that sit boulders, deposits (world-frame prisms and pyramids with exact
//! volumes) and an aggradation reach, each epoch with its own set.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Dense centreline spacing (m).
const DS: f64 = 0.25;

/// A smooth random function of chainage: a few sines with seeded phases, in [-1, 1].
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Smooth {
    terms: Vec<(f64, f64, f64)>, // (wavelength m, phase, weight)
}

impl Smooth {
    fn new(rng: &mut ChaCha8Rng, wavelengths: &[f64]) -> Smooth {
        let total: f64 = wavelengths.len() as f64;
        Smooth {
            terms: wavelengths
                .iter()
                .map(|&l| (l * rng.random_range(0.8..1.25), rng.random_range(0.0..2.0 * PI), 1.0 / total))
                .collect(),
        }
    }

    fn at(&self, s: f64) -> f64 {
        self.terms.iter().map(|(l, p, w)| w * (2.0 * PI * s / l + p).sin()).sum()
    }
}

/// A wall reach whose foot is recessed by a notch under an overhang.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Undercut {
    /// +1 left wall, -1 right wall.
    pub side: f64,
    pub s0: f64,
    pub s1: f64,
    /// Notch depth beyond the wall foot (m) in the middle of the reach.
    pub depth_m: f64,
    /// Notch height above the bed (m).
    pub height_m: f64,
}

impl Undercut {
    /// Notch depth at `s` (tapered at both ends over 5 m), 0 outside.
    fn depth_at(&self, s: f64) -> f64 {
        if s <= self.s0 || s >= self.s1 {
            return 0.0;
        }
        let ramp = ((s - self.s0).min(self.s1 - s) / 5.0).min(1.0);
        self.depth_m * ramp
    }
}

/// A bed feature that is not a deposit.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Boulder {
    pub xy: [f64; 2],
    pub radius_m: f64,
    pub height_m: f64,
}

/// A deposit body's shape: thickness above the ground as a function of world xy.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// A talus prism lying against a wall, `length_m` along `axis_rad`. Its section is
    /// a triangle in plan distance `b` from `back_xy` (a point on the wall, in the
    /// direction `out_rad` into the channel): thickness rises from 0 at the wall
    /// (`b = 0`) to `height_m` at the wall foot (`b = inner_m`, where the wall is
    /// `height_m` high, so the top is level) and falls to 0 `width_m` into the bed.
    Prism { back_xy: [f64; 2], axis_rad: f64, out_rad: f64, length_m: f64, inner_m: f64, width_m: f64, height_m: f64 },
    /// A lying pyramid on a `a_m × b_m` rectangle (side `a` along `axis_rad`).
    Pyramid { centre_xy: [f64; 2], axis_rad: f64, a_m: f64, b_m: f64, height_m: f64 },
}

impl Shape {
    pub fn thickness(&self, x: f64, y: f64) -> f64 {
        match *self {
            Shape::Prism { back_xy, axis_rad, out_rad, length_m, inner_m, width_m, height_m } => {
                let (dx, dy) = (x - back_xy[0], y - back_xy[1]);
                let a = dx * axis_rad.cos() + dy * axis_rad.sin();
                let b = dx * out_rad.cos() + dy * out_rad.sin();
                if a.abs() > length_m / 2.0 || !(0.0..=inner_m + width_m).contains(&b) {
                    0.0
                } else if b < inner_m {
                    height_m * b / inner_m
                } else {
                    height_m * (1.0 - (b - inner_m) / width_m)
                }
            }
            Shape::Pyramid { centre_xy, axis_rad, a_m, b_m, height_m } => {
                let (dx, dy) = (x - centre_xy[0], y - centre_xy[1]);
                let a = dx * axis_rad.cos() + dy * axis_rad.sin();
                let b = -dx * axis_rad.sin() + dy * axis_rad.cos();
                let t = (1.0 - a.abs() / (a_m / 2.0)).min(1.0 - b.abs() / (b_m / 2.0));
                height_m * t.max(0.0)
            }
        }
    }

    /// Exact volume (m³).
    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Prism { length_m, inner_m, width_m, height_m, .. } => {
                0.5 * (inner_m + width_m) * height_m * length_m
            }
            Shape::Pyramid { a_m, b_m, height_m, .. } => a_m * b_m * height_m / 3.0,
        }
    }

    /// Exact horizontal centroid of the body.
    pub fn centroid_xy(&self) -> [f64; 2] {
        match *self {
            Shape::Prism { back_xy, out_rad, inner_m, width_m, .. } => {
                // centroid of the triangle (0, inner, inner + width) in b
                let b = (2.0 * inner_m + width_m) / 3.0;
                [back_xy[0] + b * out_rad.cos(), back_xy[1] + b * out_rad.sin()]
            }
            Shape::Pyramid { centre_xy, .. } => centre_xy,
        }
    }

    /// A bounding box `[xmin, ymin, xmax, ymax]` of the footprint.
    pub fn bbox(&self) -> [f64; 4] {
        let r = match *self {
            Shape::Prism { back_xy, length_m, inner_m, width_m, .. } => {
                (back_xy, 0.5 * length_m.hypot(2.0 * (inner_m + width_m)))
            }
            Shape::Pyramid { centre_xy, a_m, b_m, .. } => (centre_xy, 0.5 * a_m.hypot(b_m)),
        };
        [r.0[0] - r.1, r.0[1] - r.1, r.0[0] + r.1, r.0[1] + r.1]
    }

    /// The same body with its thickness scaled by `f` (volume × f).
    pub fn scaled(&self, f: f64) -> Shape {
        let mut s = *self;
        match &mut s {
            Shape::Prism { height_m, .. } | Shape::Pyramid { height_m, .. } => *height_m *= f,
        }
        s
    }
}

/// A named deposit with its shape in each epoch (`None`: absent).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Deposit {
    pub name: String,
    pub from: Option<Shape>,
    pub to: Option<Shape>,
}

/// A reach whose whole bed rises by `thickness_m` between the epochs.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Aggradation {
    pub s0: f64,
    pub s1: f64,
    pub thickness_m: f64,
    /// Length of the linear ramp at each end (m).
    pub ramp_m: f64,
}

impl Aggradation {
    pub fn at(&self, s: f64) -> f64 {
        if s <= self.s0 || s >= self.s1 {
            return 0.0;
        }
        self.thickness_m * ((s - self.s0).min(self.s1 - s) / self.ramp_m).min(1.0)
    }
}

/// Which epoch of the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Epoch {
    From,
    To,
}

/// What part of a cross section a profile segment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Bed,
    NotchFloor,
    NotchWall,
    NotchRoof,
    Wall,
    Hillslope,
}

/// The gully's geometry parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GullySpec {
    pub seed: u64,
    /// Bed elevation and position of chainage 0 (world x, y, z).
    pub origin: [f64; 3],
    /// Initial direction of the channel up-gully, degrees counter-clockwise from east.
    pub heading_deg: f64,
    pub length_m: f64,
    pub climb_m: f64,
    /// Lateral retreat of the undercut wall between the epochs (m).
    pub bank_retreat_m: f64,
}

impl Default for GullySpec {
    fn default() -> Self {
        GullySpec {
            seed: 1,
            origin: [452_130.0, 3_430_180.0, 1_600.0],
            heading_deg: 35.0,
            length_m: 1150.0,
            climb_m: 150.0,
            bank_retreat_m: 1.0,
        }
    }
}

/// The true gully of both epochs.
pub struct Gully {
    pub spec: GullySpec,
    xy: Vec<[f64; 2]>,
    tangent: Vec<[f64; 2]>,
    heading: Smooth,
    half_width: [Smooth; 2],
    wall_height: [Smooth; 2],
    wall_angle: [Smooth; 2],
    bed_wave: Smooth,
    pub undercuts: Vec<Undercut>,
    pub boulders: Vec<Boulder>,
    /// Chainage ranges of pools (water: no LiDAR return from the bed).
    pub pools: Vec<(f64, f64)>,
    pub deposits: Vec<Deposit>,
    pub aggradation: Aggradation,
    tree: ImmutableKdTree<f64, 2>,
}

impl Gully {
    /// Builds the gully; every random choice comes from `spec.seed`.
    pub fn new(spec: GullySpec) -> Gully {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x0067_756c_6c79);
        let heading = Smooth::new(&mut rng, &[700.0, 330.0, 160.0]);
        let half_width = [Smooth::new(&mut rng, &[260.0, 110.0, 45.0]), Smooth::new(&mut rng, &[230.0, 95.0, 50.0])];
        let wall_height = [Smooth::new(&mut rng, &[300.0, 130.0]), Smooth::new(&mut rng, &[280.0, 120.0])];
        let wall_angle = [Smooth::new(&mut rng, &[210.0, 70.0]), Smooth::new(&mut rng, &[190.0, 80.0])];
        let bed_wave = Smooth::new(&mut rng, &[150.0, 60.0, 25.0]);
        let n = (spec.length_m / DS).ceil() as usize + 1;
        let h0 = spec.heading_deg.to_radians();
        let mut xy = Vec::with_capacity(n);
        let mut tangent = Vec::with_capacity(n);
        let mut p = [spec.origin[0], spec.origin[1]];
        for i in 0..n {
            let s = i as f64 * DS;
            let th = h0 + 0.9 * (heading.at(s) - heading.at(0.0));
            xy.push(p);
            tangent.push([th.cos(), th.sin()]);
            // midpoint rule for the next point
            let thm = h0 + 0.9 * (heading.at(s + DS / 2.0) - heading.at(0.0));
            p = [p[0] + DS * thm.cos(), p[1] + DS * thm.sin()];
        }
        let tree = ImmutableKdTree::new_from_slice(&xy).expect("a centreline has points");
        let mut g = Gully {
            spec: spec.clone(),
            xy,
            tangent,
            heading,
            half_width,
            wall_height,
            wall_angle,
            bed_wave,
            undercuts: Vec::new(),
            boulders: Vec::new(),
            pools: Vec::new(),
            deposits: Vec::new(),
            aggradation: Aggradation { s0: 0.0, s1: 0.0, thickness_m: 0.0, ramp_m: 1.0 },
            tree,
        };
        g.place_features(&mut rng);
        g
    }

    /// Features at chainages scaled to the gully length; all change lies in the
    /// lower 55 % (the second survey's range).
    fn place_features(&mut self, rng: &mut ChaCha8Rng) {
        let l = self.spec.length_m;
        let at = |f: f64| f * l;
        self.undercuts = vec![
            Undercut { side: 1.0, s0: at(0.30), s1: at(0.30) + 45.0, depth_m: 3.0, height_m: 2.5 },
            Undercut { side: -1.0, s0: at(0.72), s1: at(0.72) + 35.0, depth_m: 2.5, height_m: 2.0 },
        ];
        self.pools = vec![(at(0.22), at(0.22) + 12.0), (at(0.66), at(0.66) + 15.0)];
        for _ in 0..((l / 25.0) as usize) {
            let s = rng.random_range(5.0..l - 5.0);
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let w = self.half_width_at(s, side);
            let n = side * rng.random_range(0.1..0.8) * w;
            self.boulders.push(Boulder {
                xy: self.world_xy(s, n),
                radius_m: rng.random_range(0.6..1.6),
                height_m: rng.random_range(0.4..1.2),
            });
        }
        // deposits: (name, station, side, change)
        let prism = |g: &Gully, s: f64, side: f64, len: f64, width: f64, h: f64| {
            let w = g.half_width_at(s, side);
            let inner = h / g.wall_angle_at(s, side).tan();
            let t = g.tangent_at(s);
            let axis = t[1].atan2(t[0]);
            Shape::Prism {
                back_xy: g.world_xy(s, side * (w + inner)),
                axis_rad: axis,
                out_rad: axis - side * PI / 2.0,
                length_m: len,
                inner_m: inner,
                width_m: width,
                height_m: h,
            }
        };
        let s_c = at(0.12);
        let collapsed_from = prism(self, s_c, 1.0, 30.0, 7.0, 6.0); // 630 m³
        let v = collapsed_from.volume();
        let t = self.tangent_at(s_c + 9.0);
        let axis = t[1].atan2(t[0]);
        let (a, b) = (26.0, 10.0);
        let h = 3.0 * v / (a * b);
        let w = self.half_width_at(s_c + 9.0, 1.0);
        let collapsed_to = Shape::Pyramid {
            centre_xy: self.world_xy(s_c + 9.0, 1.0 * (w - b / 2.0 - 0.6)),
            axis_rad: axis,
            a_m: a,
            b_m: b,
            height_m: h,
        };
        let s_e = at(0.40);
        let eroded = prism(self, s_e, -1.0, 24.0, 6.0, 5.0); // 360 m³
        let s_n = at(0.50);
        let wn = self.half_width_at(s_n, 1.0).min(self.half_width_at(s_n, -1.0));
        let tn = self.tangent_at(s_n);
        let new = Shape::Pyramid {
            centre_xy: self.world_xy(s_n, 0.0),
            axis_rad: tn[1].atan2(tn[0]),
            a_m: 20.0,
            b_m: (1.6 * wn).min(14.0),
            height_m: 2.4,
        };
        let s_u = at(0.80);
        let unchanged = prism(self, s_u, 1.0, 28.0, 6.5, 5.5); // 500 m³, beyond the second survey
        let s_k = at(0.07);
        let unchanged_low = prism(self, s_k, -1.0, 16.0, 5.0, 3.0); // 120 m³, in both
        self.deposits = vec![
            Deposit { name: "collapse".into(), from: Some(collapsed_from), to: Some(collapsed_to) },
            Deposit { name: "eroded".into(), from: Some(eroded), to: Some(eroded.scaled(0.55)) },
            Deposit { name: "new".into(), from: None, to: Some(new) },
            Deposit { name: "stable_low".into(), from: Some(unchanged_low), to: Some(unchanged_low) },
            Deposit { name: "stable_high".into(), from: Some(unchanged), to: Some(unchanged) },
        ];
        self.aggradation = Aggradation { s0: at(0.17), s1: at(0.17) + 40.0, thickness_m: 0.6, ramp_m: 5.0 };
    }

    fn index_at(&self, s: f64) -> (usize, f64) {
        let f = (s / DS).clamp(0.0, (self.xy.len() - 1) as f64);
        let i = (f.floor() as usize).min(self.xy.len() - 2);
        (i, f - i as f64)
    }

    /// Centreline point at chainage `s`.
    pub fn centre(&self, s: f64) -> [f64; 2] {
        let (i, f) = self.index_at(s);
        let (a, b) = (self.xy[i], self.xy[i + 1]);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// Unit tangent (up-gully) at `s`.
    pub fn tangent_at(&self, s: f64) -> [f64; 2] {
        let (i, f) = self.index_at(s);
        let (a, b) = (self.tangent[i], self.tangent[i + 1]);
        let t = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
        let n = t[0].hypot(t[1]);
        [t[0] / n, t[1] / n]
    }

    /// World xy of channel coordinates (s, n), n positive to the left.
    pub fn world_xy(&self, s: f64, n: f64) -> [f64; 2] {
        let c = self.centre(s);
        let t = self.tangent_at(s);
        [c[0] - n * t[1], c[1] + n * t[0]]
    }

    /// Channel coordinates (s, n) of a world point.
    pub fn locate(&self, x: f64, y: f64) -> (f64, f64) {
        let nn = self.tree.query(&[x, y]).nearest_one::<SquaredEuclidean<f64>>().execute();
        let i = nn.item as usize;
        let (c, t) = (self.xy[i], self.tangent[i]);
        let (dx, dy) = (x - c[0], y - c[1]);
        let s = i as f64 * DS + dx * t[0] + dy * t[1];
        let c2 = self.centre(s);
        let t2 = self.tangent_at(s);
        (s, -(x - c2[0]) * t2[1] + (y - c2[1]) * t2[0])
    }

    pub fn bed_z(&self, s: f64) -> f64 {
        let l = self.spec.length_m;
        let f = (s / l).clamp(0.0, 1.0);
        // steepening up-gully, plus gentle steps
        self.spec.origin[2]
            + self.spec.climb_m * (0.8 * f + 0.2 * f * f)
            + 1.5 * (self.bed_wave.at(s) - self.bed_wave.at(0.0))
    }

    fn side_idx(side: f64) -> usize {
        if side > 0.0 { 0 } else { 1 }
    }

    /// Bed half-width on a side (m): bed widths 8–25 m.
    pub fn half_width_at(&self, s: f64, side: f64) -> f64 {
        4.0 + 4.25 * (1.0 + self.half_width[Self::side_idx(side)].at(s))
    }

    /// Wall height on a side (m): 15–40 m.
    pub fn wall_height_at(&self, s: f64, side: f64) -> f64 {
        27.5 + 12.5 * self.wall_height[Self::side_idx(side)].at(s)
    }

    /// Wall angle from horizontal (rad): 58–82°.
    pub fn wall_angle_at(&self, s: f64, side: f64) -> f64 {
        (70.0 + 12.0 * self.wall_angle[Self::side_idx(side)].at(s)).to_radians()
    }

    /// Notch depth of the undercut on a side at `s` in an epoch.
    pub fn notch_at(&self, s: f64, side: f64, epoch: Epoch) -> (f64, f64) {
        for u in &self.undercuts {
            if u.side == side {
                let d = u.depth_at(s);
                if d > 0.0 {
                    let grow = if epoch == Epoch::To && u.side > 0.0 {
                        self.spec.bank_retreat_m * (d / u.depth_m)
                    } else {
                        0.0
                    };
                    return (d + grow, u.height_m);
                }
            }
        }
        (0.0, 0.0)
    }

    /// One side's profile from the bed centre outward: vertices `(|n|, z above bed)`
    /// and the part each segment (vertex i to i+1) is.
    pub fn side_profile(&self, s: f64, side: f64, epoch: Epoch) -> (Vec<[f64; 2]>, Vec<Part>) {
        let w = self.half_width_at(s, side);
        let h = self.wall_height_at(s, side);
        let cot = 1.0 / self.wall_angle_at(s, side).tan();
        let (u, hu) = self.notch_at(s, side, epoch);
        let top = [w + h * cot, h];
        let hill = [top[0] + 25.0, h + 25.0 * 0.35];
        if u > hu * cot {
            (
                vec![[0.0, 0.0], [w, 0.0], [w + u, 0.0], [w + u, hu], [w + hu * cot, hu], top, hill],
                vec![Part::Bed, Part::NotchFloor, Part::NotchWall, Part::NotchRoof, Part::Wall, Part::Hillslope],
            )
        } else {
            (vec![[0.0, 0.0], [w, 0.0], top, hill], vec![Part::Bed, Part::Wall, Part::Hillslope])
        }
    }

    fn in_pool(&self, s: f64) -> bool {
        self.pools.iter().any(|&(a, b)| s >= a && s <= b)
    }

    /// Whether the bed at `s` is under water (no LiDAR return).
    pub fn is_pool(&self, s: f64) -> bool {
        self.in_pool(s)
    }

    /// Boulder height at a world point.
    pub fn boulder_z(&self, x: f64, y: f64) -> f64 {
        self.boulders
            .iter()
            .map(|b| {
                let r2 = (x - b.xy[0]).powi(2) + (y - b.xy[1]).powi(2);
                let q = 1.0 - r2 / (b.radius_m * b.radius_m);
                if q > 0.0 { b.height_m * q.sqrt() } else { 0.0 }
            })
            .fold(0.0, f64::max)
    }

    /// Deposit thickness (all deposits and the aggradation reach on the bed) at a world point.
    pub fn deposit_thickness(&self, x: f64, y: f64, s: f64, on_bed: bool, epoch: Epoch) -> f64 {
        let mut t = 0.0;
        for d in &self.deposits {
            let shape = match epoch {
                Epoch::From => d.from,
                Epoch::To => d.to,
            };
            if let Some(sh) = shape {
                let b = sh.bbox();
                if x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3] {
                    t += sh.thickness(x, y);
                }
            }
        }
        if on_bed && epoch == Epoch::To {
            t += self.aggradation.at(s);
        }
        t
    }

    /// The surface point of profile position (s, side, |n|, z above bed) with its
    /// additions (boulders and deposits on upward-facing parts).
    pub fn surface_point(&self, s: f64, side: f64, n_abs: f64, z_rel: f64, part: Part, epoch: Epoch) -> [f64; 3] {
        let [x, y] = self.world_xy(s, side * n_abs);
        let mut z = self.bed_z(s) + z_rel;
        if matches!(part, Part::Bed | Part::NotchFloor | Part::Wall) {
            if part != Part::Wall {
                z += self.boulder_z(x, y);
            }
            z += self.deposit_thickness(x, y, s, part == Part::Bed, epoch);
        }
        [x, y, z]
    }

    /// The channel floor at a world point: the lowest surface there (under an
    /// overhang, the notch floor), with deposits. `None` outside the modelled
    /// range of chainage.
    pub fn floor_z(&self, x: f64, y: f64, epoch: Epoch) -> Option<f64> {
        let (s, n) = self.locate(x, y);
        if s < 0.0 || s > self.spec.length_m {
            return None;
        }
        let side = if n >= 0.0 { 1.0 } else { -1.0 };
        let (v, parts) = self.side_profile(s, side, epoch);
        let a = n.abs();
        // the first segment from the centre that spans |n| is the lowest surface there
        for (k, part) in parts.iter().enumerate() {
            let (p, q) = (v[k], v[k + 1]);
            if q[0] == p[0] {
                continue;
            }
            let (lo, hi) = if p[0] < q[0] { (p[0], q[0]) } else { (q[0], p[0]) };
            if a >= lo && a <= hi && *part != Part::NotchRoof {
                let z_rel = p[1] + (a - p[0]) / (q[0] - p[0]) * (q[1] - p[1]);
                return Some(self.surface_point(s, side, a, z_rel, *part, epoch)[2]);
            }
        }
        None
    }

    /// Distance (m) of a world point to the true surface, measured in the cross
    /// section through it (the profile with boulders and deposits, sampled every 0.1 m).
    pub fn distance_to_surface(&self, p: [f64; 3], epoch: Epoch) -> f64 {
        let (s, n) = self.locate(p[0], p[1]);
        let s = s.clamp(0.0, self.length());
        let side = if n >= 0.0 { 1.0 } else { -1.0 };
        let (v, parts) = self.side_profile(s, side, epoch);
        let mut line: Vec<[f64; 2]> = Vec::new();
        for (k, part) in parts.iter().enumerate() {
            let len = (v[k + 1][0] - v[k][0]).hypot(v[k + 1][1] - v[k][1]);
            let steps = ((len / 0.1).ceil() as usize).max(1);
            for i in 0..=steps {
                let f = i as f64 / steps as f64;
                let (na, z) = (v[k][0] + f * (v[k + 1][0] - v[k][0]), v[k][1] + f * (v[k + 1][1] - v[k][1]));
                line.push([na, self.surface_point(s, side, na, z, *part, epoch)[2]]);
            }
        }
        let q = [n.abs(), p[2]];
        line.windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l2 = dx * dx + dy * dy;
                let t = if l2 > 0.0 { (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
                (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// True colour (8 bits a channel) of a surface point of a given part.
    pub fn colour(&self, p: [f64; 3], part: Part, s: f64, side: f64, epoch: Epoch) -> [u8; 3] {
        let h_rel = p[2] - self.bed_z(s);
        let wall_h = self.wall_height_at(s, side);
        match part {
            Part::Hillslope => [70, 120, 55],
            Part::Wall if h_rel > 0.75 * wall_h => [70, 120, 55],
            Part::Wall | Part::NotchWall | Part::NotchRoof => [72, 70, 76],
            Part::Bed | Part::NotchFloor => {
                if self.deposit_thickness(p[0], p[1], s, part == Part::Bed, epoch) > 0.05 {
                    [150, 148, 142]
                } else if (h_rel * 3.0 + s * 0.05).sin() > 0.7 {
                    [125, 95, 70]
                } else {
                    [118, 118, 115]
                }
            }
        }
    }

    /// Chainage of the last dense centreline sample.
    pub fn length(&self) -> f64 {
        (self.xy.len() - 1) as f64 * DS
    }

    /// The dense centreline (world xy every 0.25 m).
    pub fn centreline(&self) -> &[[f64; 2]] {
        &self.xy
    }

    /// Heading function (for the walker's smooth path).
    pub fn heading_wave(&self, s: f64) -> f64 {
        self.heading.at(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_inverts_world_xy() {
        let g = Gully::new(GullySpec::default());
        for &(s, n) in &[(10.0, 0.0), (300.0, 7.5), (612.3, -11.0), (1000.0, 30.0)] {
            let [x, y] = g.world_xy(s, n);
            let (s2, n2) = g.locate(x, y);
            assert!((s - s2).abs() < 0.01 && (n - n2).abs() < 0.01, "({s},{n}) -> ({s2},{n2})");
        }
    }

    #[test]
    fn shapes_have_their_volumes() {
        let p = Shape::Prism {
            back_xy: [0.0, 0.0],
            inner_m: 2.0,
            axis_rad: 0.3,
            out_rad: 0.3 - PI / 2.0,
            length_m: 30.0,
            width_m: 7.0,
            height_m: 6.0,
        };
        let q = Shape::Pyramid { centre_xy: [5.0, 5.0], axis_rad: 1.1, a_m: 26.0, b_m: 10.0, height_m: 2.0 };
        for sh in [p, q] {
            let b = sh.bbox();
            let h = 0.02;
            let mut v = 0.0;
            let mut cx = 0.0;
            let mut x = b[0] + h / 2.0;
            while x < b[2] {
                let mut y = b[1] + h / 2.0;
                while y < b[3] {
                    let t = sh.thickness(x, y);
                    v += t * h * h;
                    cx += t * x * h * h;
                    y += h;
                }
                x += h;
            }
            assert!((v - sh.volume()).abs() / sh.volume() < 0.005, "{v} vs {}", sh.volume());
            assert!((cx / v - sh.centroid_xy()[0]).abs() < 0.05);
        }
    }

    #[test]
    fn geometry_is_within_the_stated_ranges() {
        let g = Gully::new(GullySpec::default());
        let mut s = 0.0;
        while s < g.length() {
            for side in [1.0, -1.0] {
                let bed = g.half_width_at(s, 1.0) + g.half_width_at(s, -1.0);
                assert!((8.0..=25.0).contains(&bed), "bed width {bed} at {s}");
                assert!((15.0..=40.0).contains(&g.wall_height_at(s, side)));
            }
            s += 5.0;
        }
        let climb = g.bed_z(g.length()) - g.bed_z(0.0);
        assert!((120.0..=180.0).contains(&climb), "climb {climb}");
    }
}
