//! `ascdams dod OLD NEW --out DIR` (contract section 2.2): two DEMs from any survey
//! in, `dod.tif` (the raw difference), `lod.tif` (each cell's threshold),
//! `budget.json` (`change::gcd::Budget`) and `dod.png` out. The stage is
//! `change::gcd`; reading, checking and writing happen here.

use crate::change::gcd::{self, Budget, ErrorModel, Sigma};
use crate::io::raster::{read_grid, same_crs, write_geotiff};
use crate::io::{IoError, atomic};
use crate::raster::Grid;
use std::path::{Path, PathBuf};

/// One DEM's σ as the command line gives it: a number (m) or a raster.
#[derive(Debug, Clone, PartialEq)]
pub enum SigmaArg {
    Value(f64),
    Raster(PathBuf),
}

impl SigmaArg {
    /// A number when it parses as one, else a raster's path.
    pub fn parse(s: &str) -> SigmaArg {
        s.trim().parse::<f64>().map_or_else(|_| SigmaArg::Raster(PathBuf::from(s)), SigmaArg::Value)
    }
}

/// How the level of detection is set (at most one of `lod_m` and the σ pair).
#[derive(Debug, Clone, Default)]
pub struct DodOptions {
    pub lod_m: Option<f64>,
    pub sigma_old: Option<SigmaArg>,
    pub sigma_new: Option<SigmaArg>,
    /// With the σ pair: a probabilistic threshold at this confidence.
    pub confidence: Option<f64>,
}

/// Why `dod` refused; nothing was written.
#[derive(Debug, thiserror::Error)]
pub enum DodError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("{detail}")]
    Usage { detail: String },
}

/// What `dod` wrote.
#[derive(Debug, Clone)]
pub struct DodOutput {
    pub budget: Budget,
    pub files: Vec<PathBuf>,
}

fn usage(detail: impl Into<String>) -> DodError {
    DodError::Usage { detail: detail.into() }
}

fn model_of(o: &DodOptions, sigma: impl Fn(&SigmaArg) -> Result<Sigma, DodError>) -> Result<ErrorModel, DodError> {
    let positive = |v: f64, what: &str| {
        if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(usage(format!("{what} must be 0 m or more, found {v}"))) }
    };
    match (o.lod_m, &o.sigma_old, &o.sigma_new, o.confidence) {
        (Some(_), Some(_), _, _) | (Some(_), _, Some(_), _) => {
            Err(usage("give --lod or --sigma-old and --sigma-new, not both"))
        }
        (Some(_), None, None, Some(_)) => Err(usage("--confidence needs --sigma-old and --sigma-new")),
        (Some(l), None, None, None) => Ok(ErrorModel::MinLod(positive(l, "--lod")?)),
        (None, Some(a), Some(b), c) => {
            let (old, new) = (sigma(a)?, sigma(b)?);
            for (s, what) in [(&old, "--sigma-old"), (&new, "--sigma-new")] {
                if let Sigma::Value(v) = s {
                    positive(*v, what)?;
                }
            }
            match c {
                None => Ok(ErrorModel::Propagated { old, new }),
                Some(c) if c > 0.0 && c < 1.0 => Ok(ErrorModel::Probabilistic { old, new, confidence: c }),
                Some(c) => Err(usage(format!("--confidence must lie between 0 and 1 (0.95 is 95 %), found {c}"))),
            }
        }
        (None, Some(_), None, _) | (None, None, Some(_), _) => {
            Err(usage("--sigma-old and --sigma-new go together: give both"))
        }
        (None, None, None, Some(_)) => Err(usage("--confidence needs --sigma-old and --sigma-new")),
        (None, None, None, None) => Ok(ErrorModel::MinLod(0.0)),
    }
}

/// A DEM and its CRS, refused unless projected.
fn read_dem(path: &Path) -> Result<(Grid, String), DodError> {
    let (g, crs) = read_grid(path)?;
    let Some(crs) = crs.filter(|c| !c.is_empty()) else {
        return Err(IoError::content(path, "the DEM has no CRS: assign one with `gdal_edit.py -a_srs EPSG:…`").into());
    };
    let facts = crate::io::raster::crs_facts(&crs).map_err(|e| IoError::content(path, e))?;
    if !facts.projected {
        return Err(IoError::content(
            path,
            "the DEM's CRS is not projected (metres are needed for volumes): reproject it with `gdalwarp -t_srs`",
        )
        .into());
    }
    Ok((g, crs))
}

/// Differences `new` − `old` into `out` (created), as `ascdams dod` does.
pub fn run_dod(old: &Path, new: &Path, out: &Path, o: &DodOptions) -> Result<DodOutput, DodError> {
    // the options first: a mistake in them is named before any raster is read
    model_of(o, |_| Ok(Sigma::Value(0.0)))?;
    let (a, crs) = read_dem(old)?;
    let (b, crs_b) = read_dem(new)?;
    if !same_crs(&crs, &crs_b) {
        return Err(usage(format!(
            "{} and {} are in different CRSs: reproject one onto the other's with `gdalwarp -t_srs`",
            old.display(),
            new.display()
        )));
    }
    let resampled = !gcd::aligned(&a, &b) || (a.width, a.height, a.x0, a.y0) != (b.width, b.height, b.x0, b.y0);
    let b = if resampled { gcd::resample_onto(&b, &a) } else { b };
    let sigma = |s: &SigmaArg| -> Result<Sigma, DodError> {
        match s {
            SigmaArg::Value(v) => Ok(Sigma::Value(*v)),
            SigmaArg::Raster(p) => {
                let (g, c) = read_grid(p)?;
                if let Some(c) = c.filter(|c| !c.is_empty())
                    && !same_crs(&c, &crs)
                {
                    return Err(IoError::content(p, format!("the σ raster is not in {}'s CRS", old.display())).into());
                }
                let g = if gcd::aligned(&g, &a) && (g.width, g.height, g.x0, g.y0) == (a.width, a.height, a.x0, a.y0) {
                    g
                } else {
                    gcd::resample_onto(&g, &a)
                };
                Ok(Sigma::Raster(g.data.iter().map(|&v| if g.is_nodata(v) { f32::NAN } else { v }).collect()))
            }
        }
    };
    let model = model_of(o, sigma)?;
    let d = gcd::difference(&a, &b, &model, resampled);
    if d.budget.cells_compared == 0 {
        return Err(usage(format!(
            "{} and {} share no cell with a value in both: they do not overlap",
            old.display(),
            new.display()
        )));
    }
    // no product may land on an input
    let inputs: Vec<PathBuf> = [Some(old), Some(new)]
        .into_iter()
        .flatten()
        .map(Path::to_path_buf)
        .chain([&o.sigma_old, &o.sigma_new].into_iter().flatten().filter_map(|s| match s {
            SigmaArg::Raster(p) => Some(p.clone()),
            SigmaArg::Value(_) => None,
        }))
        .collect();
    let files: Vec<PathBuf> = ["dod.tif", "lod.tif", "budget.json", "dod.png"].iter().map(|n| out.join(n)).collect();
    for f in &files {
        if let Some(i) = inputs.iter().find(|i| super::guard::same_file(i, f)) {
            return Err(usage(format!(
                "the product {} would overwrite the input {}: give another --out",
                f.display(),
                i.display()
            )));
        }
    }
    write_geotiff(&files[0], &d.dod, &crs)?;
    write_geotiff(&files[1], &d.lod, &crs)?;
    let json = serde_json::to_string_pretty(&d.budget).expect("a budget serialises");
    atomic::write_bytes(&files[2], json)?;
    let lod: Vec<f32> = d.lod.data.iter().map(|&v| if d.lod.is_nodata(v) { f32::NAN } else { v }).collect();
    // the files' names, with their folders' when the names alone are one
    let label = |p: &Path| {
        let name = p.file_name().unwrap_or_default().to_string_lossy().into_owned();
        match p.parent().and_then(|d| d.file_name()) {
            Some(d) if old.file_name() == new.file_name() => format!("{}/{name}", d.to_string_lossy()),
            _ => name,
        }
    };
    let title = format!("DEM of difference, {} minus {}", label(new), label(old));
    crate::report::figures::dod_grid_map(&files[3], &d.dod, &lod, &title, |_| Ok(false))?;
    Ok(DodOutput { budget: d.budget, files })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_model_is_chosen_and_a_mixed_one_refused() {
        let none = |_: &SigmaArg| -> Result<Sigma, DodError> { Ok(Sigma::Value(0.1)) };
        let o = |lod, a: Option<f64>, b: Option<f64>, c| DodOptions {
            lod_m: lod,
            sigma_old: a.map(SigmaArg::Value),
            sigma_new: b.map(SigmaArg::Value),
            confidence: c,
        };
        assert_eq!(model_of(&o(Some(0.2), None, None, None), none).unwrap(), ErrorModel::MinLod(0.2));
        assert!(matches!(model_of(&o(None, Some(0.1), Some(0.1), None), none).unwrap(), ErrorModel::Propagated { .. }));
        assert!(matches!(
            model_of(&o(None, Some(0.1), Some(0.1), Some(0.9)), none).unwrap(),
            ErrorModel::Probabilistic { .. }
        ));
        for bad in [
            o(Some(0.2), Some(0.1), Some(0.1), None),
            o(None, Some(0.1), None, None),
            o(None, Some(0.1), Some(0.1), Some(95.0)),
            o(Some(-1.0), None, None, None),
            o(None, None, None, Some(0.9)),
        ] {
            assert!(model_of(&bad, none).is_err(), "{bad:?}");
        }
        assert_eq!(SigmaArg::parse("0.05"), SigmaArg::Value(0.05));
        assert_eq!(SigmaArg::parse("s.tif"), SigmaArg::Raster("s.tif".into()));
    }
}
