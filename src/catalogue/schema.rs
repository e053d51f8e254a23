//! The catalogue as written: plain serde structs, unknown keys refused, spans
//! kept so validation can name lines.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCatalogue {
    pub site: RawSite,
    #[serde(default)]
    pub defaults: Option<Spanned<toml::Table>>,
    #[serde(default)]
    pub epoch: Vec<Spanned<RawEpoch>>,
    #[serde(default)]
    pub comparison: Vec<Spanned<RawComparison>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSite {
    pub name: Spanned<String>,
    pub crs: Spanned<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEpoch {
    pub id: Spanned<String>,
    pub date: Spanned<toml::Value>,
    pub map: Spanned<String>,
    #[serde(default)]
    pub trajectory: Option<Spanned<String>>,
    #[serde(default)]
    pub barometer: Option<Spanned<String>>,
    #[serde(default)]
    pub dom: Option<Spanned<String>>,
    #[serde(default)]
    pub start: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    pub end: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    pub params: Option<Spanned<toml::Table>>,
    #[serde(default)]
    pub georeferenced: Option<Spanned<bool>>,
    #[serde(default)]
    pub start_accuracy_m: Option<Spanned<f64>>,
    #[serde(default)]
    pub control: Vec<Spanned<RawControl>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawControl {
    pub point: Spanned<Vec<f64>>,
    #[serde(default)]
    pub time: Option<Spanned<f64>>,
    #[serde(default)]
    pub slam: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    pub accuracy_m: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawComparison {
    pub from: Spanned<String>,
    pub to: Spanned<String>,
}
