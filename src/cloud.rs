//! The in-memory point cloud that every stage takes and returns.
//!
//! Coordinates are `f64` world (or SLAM-frame) metres, so UTM northings keep
//! sub-millimetre resolution. Attributes are optional named columns that travel
//! with each point through every stage: a stage that reorders or filters points
//! calls [`PointCloud::select`], which carries every column along, and a stage
//! that computes a new per-point result adds it with [`PointCloud::set_scalar`]
//! instead of overwriting coordinates.

use std::collections::BTreeMap;

/// An RGB colour on the LAS scale (16 bits a channel). `(0, 0, 0)` means "uncoloured".
pub type Rgb = [u16; 3];

/// A point cloud: coordinates plus optional per-point attribute columns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point coordinates in metres.
    pub xyz: Vec<[f64; 3]>,
    /// Colour, where the source has it; `[0, 0, 0]` counts as uncoloured.
    pub rgb: Option<Vec<Rgb>>,
    /// Return intensity as the source gives it (LAS: 16 bits).
    pub intensity: Option<Vec<u16>>,
    /// Acquisition time in seconds (LAS GPS time, PCD `time`).
    pub time: Option<Vec<f64>>,
    /// The trajectory keyframe that saw the point, where known.
    pub keyframe: Option<Vec<u32>>,
    /// The correction unit (index of the nearest densified trajectory point), set by DBADC.
    pub unit: Option<Vec<u32>>,
    /// Further named per-point results (change distances, densities...).
    pub scalars: BTreeMap<String, Vec<f64>>,
}

/// Axis-aligned bounds of a cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Bounds {
    /// The bounds of a set of coordinates; `None` when empty.
    pub fn of(xyz: &[[f64; 3]]) -> Option<Bounds> {
        let first = *xyz.first()?;
        let mut b = Bounds { min: first, max: first };
        for p in xyz {
            b.min = [b.min[0].min(p[0]), b.min[1].min(p[1]), b.min[2].min(p[2])];
            b.max = [b.max[0].max(p[0]), b.max[1].max(p[1]), b.max[2].max(p[2])];
        }
        Some(b)
    }
}

impl PointCloud {
    /// A cloud of bare coordinates.
    pub fn from_xyz(xyz: Vec<[f64; 3]>) -> Self {
        PointCloud { xyz, ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }

    pub fn bounds(&self) -> Option<Bounds> {
        Bounds::of(&self.xyz)
    }

    /// Whether any point carries a colour other than `(0, 0, 0)`.
    pub fn has_colour(&self) -> bool {
        self.rgb.as_ref().is_some_and(|c| c.iter().any(|c| *c != [0, 0, 0]))
    }

    /// Adds (or replaces) a named per-point result column.
    ///
    /// # Panics
    /// When `values` does not have one value per point: a programming error.
    pub fn set_scalar(&mut self, name: &str, values: Vec<f64>) {
        assert_eq!(values.len(), self.len(), "column {name} must have one value per point");
        self.scalars.insert(name.to_string(), values);
    }

    /// A new cloud of the points at `indices`, in that order, with every attribute.
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        fn pick<T: Copy>(col: &Option<Vec<T>>, idx: &[usize]) -> Option<Vec<T>> {
            col.as_ref().map(|c| idx.iter().map(|&i| c[i]).collect())
        }
        PointCloud {
            xyz: indices.iter().map(|&i| self.xyz[i]).collect(),
            rgb: pick(&self.rgb, indices),
            intensity: pick(&self.intensity, indices),
            time: pick(&self.time, indices),
            keyframe: pick(&self.keyframe, indices),
            unit: pick(&self.unit, indices),
            scalars: self.scalars.iter().map(|(k, v)| (k.clone(), indices.iter().map(|&i| v[i]).collect())).collect(),
        }
    }

    /// Checks that every attribute column has one value per point and every
    /// coordinate is finite; returns a description of the first problem.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.len();
        let lens = [
            ("rgb", self.rgb.as_ref().map(Vec::len)),
            ("intensity", self.intensity.as_ref().map(Vec::len)),
            ("time", self.time.as_ref().map(Vec::len)),
            ("keyframe", self.keyframe.as_ref().map(Vec::len)),
            ("unit", self.unit.as_ref().map(Vec::len)),
        ];
        for (name, len) in lens {
            if let Some(len) = len
                && len != n
            {
                return Err(format!("column {name} has {len} values for {n} points"));
            }
        }
        for (name, v) in &self.scalars {
            if v.len() != n {
                return Err(format!("column {name} has {} values for {n} points", v.len()));
            }
        }
        if let Some(i) = self.xyz.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(format!("point {i} has a non-finite coordinate {:?}", self.xyz[i]));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_carries_every_column() {
        let mut c = PointCloud::from_xyz(vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        c.rgb = Some(vec![[1, 2, 3], [4, 5, 6], [7, 8, 9]]);
        c.time = Some(vec![10.0, 11.0, 12.0]);
        c.set_scalar("d", vec![0.1, 0.2, 0.3]);
        let s = c.select(&[2, 0]);
        assert_eq!(s.xyz, vec![[4.0, 5.0, 6.0], [0.0, 0.0, 0.0]]);
        assert_eq!(s.rgb.unwrap(), vec![[7, 8, 9], [1, 2, 3]]);
        assert_eq!(s.time.unwrap(), vec![12.0, 10.0]);
        assert_eq!(s.scalars["d"], vec![0.3, 0.1]);
    }

    #[test]
    fn validate_finds_short_columns_and_nan() {
        let mut c = PointCloud::from_xyz(vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]);
        assert!(c.validate().is_ok());
        c.intensity = Some(vec![1]);
        assert!(c.validate().unwrap_err().contains("intensity"));
        c.intensity = None;
        c.xyz[1][2] = f64::NAN;
        assert!(c.validate().unwrap_err().contains("point 1"));
    }

    #[test]
    fn bounds_and_colour() {
        let mut c = PointCloud::from_xyz(vec![[0.0, 5.0, -1.0], [2.0, 1.0, 3.0]]);
        let b = c.bounds().unwrap();
        assert_eq!(b.min, [0.0, 1.0, -1.0]);
        assert_eq!(b.max, [2.0, 5.0, 3.0]);
        c.rgb = Some(vec![[0, 0, 0], [0, 0, 0]]);
        assert!(!c.has_colour());
        c.rgb = Some(vec![[0, 0, 0], [0, 1, 0]]);
        assert!(c.has_colour());
    }
}
