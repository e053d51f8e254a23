//! Reusing products: every product folder (an epoch's, a comparison's) holds
//! `inputs.json`, written last, recording what made it: the tool's version, a
//! BLAKE3 hash of every input file, the parameters, and the name and size of every
//! product. A re-run whose inputs and parameters hash to the same key, with every
//! product still there at its recorded size, reuses the folder; anything else runs
//! the stage again. The record is removed before a stage rewrites its folder, so a
//! run interrupted half-way is never taken for a finished one.

use crate::io::{IoError, Result, atomic};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// The record's file name.
pub const RECORD: &str = "inputs.json";

/// One input file: where it was and what it held.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Input {
    pub path: String,
    pub blake3: String,
    pub bytes: u64,
}

/// What a product folder was made from (the key hashes the rest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Key {
    pub tool: String,
    pub inputs: BTreeMap<String, Input>,
    pub params: serde_json::Value,
    /// Hex BLAKE3 of `tool`, `inputs` and `params`.
    pub key: String,
}

/// `inputs.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    #[serde(flatten)]
    pub key: Key,
    /// Product file name → bytes.
    pub products: BTreeMap<String, u64>,
}

/// BLAKE3 of a file's bytes, and its length.
pub fn hash_file(path: &Path) -> Result<(String, u64)> {
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = f.read(&mut buf).map_err(|e| IoError::os(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        bytes += n as u64;
    }
    Ok((h.finalize().to_hex().to_string(), bytes))
}

impl Key {
    /// The key of `inputs` (role → file) and `params`.
    pub fn new(inputs: &[(&str, &Path)], params: serde_json::Value) -> Result<Key> {
        let mut map = BTreeMap::new();
        for (role, path) in inputs {
            let (blake3, bytes) = hash_file(path)?;
            map.insert(role.to_string(), Input { path: path.display().to_string(), blake3, bytes });
        }
        Ok(Key::of(map, params))
    }

    /// The key of inputs already hashed (another folder's record standing for its products).
    pub fn of(inputs: BTreeMap<String, Input>, params: serde_json::Value) -> Key {
        let tool = format!("{} {}", env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION"));
        // the path of an input is where it was, not what it held: moving a survey
        // folder keeps its products
        let held: BTreeMap<&String, (&String, u64)> = inputs.iter().map(|(k, v)| (k, (&v.blake3, v.bytes))).collect();
        let text = serde_json::to_string(&(&tool, held, &params)).expect("keys serialise");
        let key = blake3::hash(text.as_bytes()).to_hex().to_string();
        Key { tool, inputs, params, key }
    }
}

/// The record in `dir`, if any and readable.
pub fn read(dir: &Path) -> Option<Record> {
    let text = std::fs::read_to_string(dir.join(RECORD)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether `dir` holds complete products made under `key`.
pub fn fresh(dir: &Path, key: &Key) -> bool {
    let Some(r) = read(dir) else { return false };
    r.key.key == key.key
        && r.products.iter().all(|(name, &bytes)| std::fs::metadata(dir.join(name)).is_ok_and(|m| m.len() == bytes))
}

/// Forgets the record before `dir`'s products are rewritten, and clears what a
/// killed run left half-written (hidden `.partial` files of the atomic writer).
pub fn invalidate(dir: &Path) -> Result<()> {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.ends_with(".partial") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    atomic::remove_if_present(&dir.join(RECORD))
}

/// Records `key` and the products now in `dir` (every visible file but the record).
pub fn record(dir: &Path, key: &Key) -> Result<()> {
    let mut products = BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(|e| IoError::os(dir, e))? {
        let entry = entry.map_err(|e| IoError::os(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let meta = entry.metadata().map_err(|e| IoError::os(&entry.path(), e))?;
        if meta.is_file() && !name.starts_with('.') && name != RECORD {
            products.insert(name, meta.len());
        }
    }
    let text = serde_json::to_string_pretty(&Record { key: key.clone(), products }).expect("records serialise");
    let path = dir.join(RECORD);
    atomic::write_bytes(&path, text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_input_or_parameter_or_product_is_not_fresh() {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("map.las");
        std::fs::write(&input, b"points").unwrap();
        let out = d.path().join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("dem.tif"), b"raster").unwrap();
        let key = Key::new(&[("map", &input)], serde_json::json!({"dem_cell_m": 0.5})).unwrap();
        assert!(!fresh(&out, &key), "no record yet");
        record(&out, &key).unwrap();
        assert!(fresh(&out, &key));
        assert_eq!(read(&out).unwrap().products.keys().collect::<Vec<_>>(), ["dem.tif"]);

        let other = Key::new(&[("map", &input)], serde_json::json!({"dem_cell_m": 0.25})).unwrap();
        assert!(!fresh(&out, &other), "a parameter changed");
        std::fs::write(&input, b"points!").unwrap();
        assert!(!fresh(&out, &Key::new(&[("map", &input)], serde_json::json!({"dem_cell_m": 0.5})).unwrap()));
        std::fs::write(&input, b"points").unwrap();
        assert!(fresh(&out, &Key::new(&[("map", &input)], serde_json::json!({"dem_cell_m": 0.5})).unwrap()));
        std::fs::write(out.join("dem.tif"), b"rast").unwrap();
        assert!(!fresh(&out, &key), "a product was cut short");
        std::fs::write(out.join("dem.tif"), b"raster").unwrap();
        std::fs::write(out.join(".dem.tif.x1.partial"), b"half").unwrap();
        invalidate(&out).unwrap();
        assert!(!fresh(&out, &key), "the record was forgotten");
        assert!(!out.join(".dem.tif.x1.partial").exists(), "a killed run's leftovers stay");
    }
}
