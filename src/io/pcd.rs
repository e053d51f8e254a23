//! PCD (the Point Cloud Library's format), as PCL, LIO-SAM and FAST-LIO write it.
//!
//! Reads and writes `DATA ascii`, `binary` and `binary_compressed` (LZF over a
//! field-by-field layout), every `TYPE`/`SIZE` pair (I1 I2 I4 I8, U1 U2 U4 U8,
//! F4 F8), `COUNT > 1`, and PCL's `_` padding fields (skipped). Values keep their
//! stored type: `F4` stays `f32` (so a packed `rgb` float keeps its bits) and
//! `F8` stays `f64` (LIO-SAM's `time`). Points whose `x`, `y` or `z` is NaN (PCL's
//! mark of an invalid point in an organised cloud) are dropped when a cloud is
//! made from the file; an infinite coordinate is an error.

use super::{IoError, Result, atomic};
use crate::cloud::PointCloud;
use std::io::Write;
use std::path::Path;

/// The storage of one field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdType {
    I1,
    I2,
    I4,
    I8,
    U1,
    U2,
    U4,
    U8,
    F4,
    F8,
}

impl PcdType {
    fn parse(kind: &str, size: &str) -> Option<PcdType> {
        use PcdType::*;
        Some(match (kind, size) {
            ("I", "1") => I1,
            ("I", "2") => I2,
            ("I", "4") => I4,
            ("I", "8") => I8,
            ("U", "1") => U1,
            ("U", "2") => U2,
            ("U", "4") => U4,
            ("U", "8") => U8,
            ("F", "4") => F4,
            ("F", "8") => F8,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        use PcdType::*;
        match self {
            I1 | U1 => 1,
            I2 | U2 => 2,
            I4 | U4 | F4 => 4,
            I8 | U8 | F8 => 8,
        }
    }

    fn kind(self) -> char {
        use PcdType::*;
        match self {
            I1 | I2 | I4 | I8 => 'I',
            U1 | U2 | U4 | U8 => 'U',
            F4 | F8 => 'F',
        }
    }
}

/// The values of one field, `points × count` of them, point-major.
#[derive(Debug, Clone, PartialEq)]
pub enum PcdValues {
    F4(Vec<f32>),
    F8(Vec<f64>),
    Int(Vec<i64>),
    UInt(Vec<u64>),
}

impl PcdValues {
    fn len(&self) -> usize {
        match self {
            PcdValues::F4(v) => v.len(),
            PcdValues::F8(v) => v.len(),
            PcdValues::Int(v) => v.len(),
            PcdValues::UInt(v) => v.len(),
        }
    }

    fn get_f64(&self, i: usize) -> f64 {
        match self {
            PcdValues::F4(v) => v[i] as f64,
            PcdValues::F8(v) => v[i],
            PcdValues::Int(v) => v[i] as f64,
            PcdValues::UInt(v) => v[i] as f64,
        }
    }

    fn get_bits_u32(&self, i: usize) -> u32 {
        match self {
            PcdValues::F4(v) => v[i].to_bits(),
            PcdValues::F8(v) => v[i] as u32,
            PcdValues::Int(v) => v[i] as u32,
            PcdValues::UInt(v) => v[i] as u32,
        }
    }
}

/// One field of a PCD file.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdField {
    pub name: String,
    pub ty: PcdType,
    pub count: usize,
    pub values: PcdValues,
}

/// How the point data is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdEncoding {
    Ascii,
    Binary,
    BinaryCompressed,
}

/// A PCD file in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Pcd {
    pub fields: Vec<PcdField>,
    pub width: usize,
    pub height: usize,
    pub points: usize,
    pub viewpoint: [f64; 7],
    pub encoding: PcdEncoding,
    /// Bytes of binary data past POINTS × the record, ignored (PCL's own binary
    /// files may carry some).
    pub trailing_bytes: usize,
}

const FMT: &str = "PCD";
/// The most an LZF stream can expand (a 3-byte back-reference copies 264 bytes).
const LZF_MAX_RATIO: usize = 88;

impl Pcd {
    /// A PCD of unorganised points from named columns (each `points` long, count 1).
    pub fn from_columns(columns: Vec<(String, PcdValues)>, encoding: PcdEncoding) -> Pcd {
        let points = columns.first().map_or(0, |(_, v)| v.len());
        let fields = columns
            .into_iter()
            .map(|(name, values)| {
                let ty = match &values {
                    PcdValues::F4(_) => PcdType::F4,
                    PcdValues::F8(_) => PcdType::F8,
                    PcdValues::Int(_) => PcdType::I4,
                    PcdValues::UInt(_) => PcdType::U4,
                };
                PcdField { name, ty, count: 1, values }
            })
            .collect();
        Pcd {
            fields,
            width: points,
            height: 1,
            points,
            viewpoint: [0., 0., 0., 1., 0., 0., 0.],
            encoding,
            trailing_bytes: 0,
        }
    }

    pub fn field(&self, name: &str) -> Option<&PcdField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// A field (first component) as `f64` values, one per point.
    pub fn column_f64(&self, name: &str) -> Option<Vec<f64>> {
        let f = self.field(name)?;
        Some((0..self.points).map(|i| f.values.get_f64(i * f.count)).collect())
    }

    /// A point cloud from `x y z` and, where present, `intensity`, `rgb`/`rgba`
    /// (packed) or `r g b`, and `time`. NaN points are dropped.
    pub fn to_cloud(&self, path: &Path) -> Result<PointCloud> {
        self.to_cloud_counted(path).map(|(c, _)| c)
    }

    /// [`Pcd::to_cloud`], and how many points with a NaN coordinate it dropped.
    pub fn to_cloud_counted(&self, path: &Path) -> Result<(PointCloud, usize)> {
        let col = |name: &str| {
            self.column_f64(name).ok_or_else(|| {
                IoError::format(path, FMT, format!("no '{name}' field (fields: {})", self.field_names()))
            })
        };
        let (x, y, z) = (col("x")?, col("y")?, col("z")?);
        let mut keep = Vec::with_capacity(self.points);
        for i in 0..self.points {
            let p = [x[i], y[i], z[i]];
            if p.iter().any(|v| v.is_nan()) {
                continue;
            }
            if p.iter().any(|v| v.is_infinite()) {
                return Err(IoError::format(path, FMT, format!("point {i} has an infinite coordinate {p:?}")));
            }
            keep.push(i);
        }
        let mut cloud = PointCloud::from_xyz(keep.iter().map(|&i| [x[i], y[i], z[i]]).collect());
        if let Some(v) = self.column_f64("intensity") {
            cloud.intensity = Some(keep.iter().map(|&i| v[i].round().clamp(0.0, 65535.0) as u16).collect());
        }
        if let Some(v) = self.column_f64("time") {
            cloud.time = Some(keep.iter().map(|&i| v[i]).collect());
        }
        let to16 = |c: u32| (c & 0xff) as u16 * 257;
        if let Some(f) = self.field("rgb").or_else(|| self.field("rgba")) {
            cloud.rgb = Some(
                keep.iter()
                    .map(|&i| {
                        let v = f.values.get_bits_u32(i * f.count);
                        [to16(v >> 16), to16(v >> 8), to16(v)]
                    })
                    .collect(),
            );
        } else if let (Some(r), Some(g), Some(b)) = (self.column_f64("r"), self.column_f64("g"), self.column_f64("b")) {
            cloud.rgb = Some(keep.iter().map(|&i| [to16(r[i] as u32), to16(g[i] as u32), to16(b[i] as u32)]).collect());
        }
        Ok((cloud, self.points - keep.len()))
    }

    /// The PCD of a cloud: `x y z` as F4 (or F8 when `f64_xyz`), then `intensity`
    /// (F4), packed `rgb` (F4) and `time` (F8) where the cloud has them.
    pub fn from_cloud(cloud: &PointCloud, encoding: PcdEncoding, f64_xyz: bool) -> Pcd {
        let axis = |k: usize| {
            if f64_xyz {
                PcdValues::F8(cloud.xyz.iter().map(|p| p[k]).collect())
            } else {
                PcdValues::F4(cloud.xyz.iter().map(|p| p[k] as f32).collect())
            }
        };
        let mut cols = vec![("x".to_string(), axis(0)), ("y".to_string(), axis(1)), ("z".to_string(), axis(2))];
        if let Some(i) = &cloud.intensity {
            cols.push(("intensity".into(), PcdValues::F4(i.iter().map(|&v| v as f32).collect())));
        }
        if let Some(c) = &cloud.rgb {
            let pack = |c: &[u16; 3]| {
                let b = |v: u16| (v / 257) as u32;
                f32::from_bits((b(c[0]) << 16) | (b(c[1]) << 8) | b(c[2]))
            };
            cols.push(("rgb".into(), PcdValues::F4(c.iter().map(pack).collect())));
        }
        if let Some(t) = &cloud.time {
            cols.push(("time".into(), PcdValues::F8(t.clone())));
        }
        Pcd::from_columns(cols, encoding)
    }

    fn field_names(&self) -> String {
        self.fields.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(" ")
    }

    fn record_len(&self) -> usize {
        self.fields.iter().map(|f| f.ty.size() * f.count).sum()
    }
}

/// Header facts, read without decoding the points.
#[derive(Debug, Clone)]
pub struct PcdHeader {
    pub fields: Vec<(String, PcdType, usize)>,
    pub width: usize,
    pub height: usize,
    pub points: usize,
    pub viewpoint: [f64; 7],
    pub encoding: PcdEncoding,
    /// Byte offset of the data section.
    pub data_start: usize,
}

/// A header word quoted in an error when it is short and plain, else described:
/// the file may be no PCD at all, and its content is not for a message to repeat.
fn token(s: &str) -> String {
    if s.len() <= 24 && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '+')) {
        format!("'{s}'")
    } else {
        format!("of {} characters", s.chars().count())
    }
}

/// Parses the header at the start of `bytes`.
pub fn parse_header(path: &Path, bytes: &[u8]) -> Result<PcdHeader> {
    let bad = |d: String| IoError::format(path, FMT, d);
    let mut pos = 0;
    let (mut names, mut sizes, mut types, mut counts) = (None, None, None, None);
    let (mut width, mut height, mut points) = (None, None, None);
    let mut viewpoint = [0., 0., 0., 1., 0., 0., 0.];
    let mut line_no = 0;
    loop {
        if pos >= bytes.len() {
            return Err(bad("the header ends before a DATA line".into()));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| bad(format!("header line {} is not text", line_no + 1)))?
            .trim();
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap().to_ascii_uppercase();
        let rest: Vec<&str> = it.collect();
        let num = |what: &str| -> Result<usize> {
            rest.first().and_then(|v| v.parse().ok()).ok_or_else(|| {
                bad(format!("header line {line_no}: {what} needs a whole number, found {}", token(&rest.join(" "))))
            })
        };
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => names = Some(rest.iter().map(|s| s.to_string()).collect::<Vec<_>>()),
            "SIZE" => sizes = Some(rest.iter().map(|s| s.to_string()).collect::<Vec<_>>()),
            "TYPE" => types = Some(rest.iter().map(|s| s.to_ascii_uppercase()).collect::<Vec<_>>()),
            "COUNT" => {
                counts = Some(
                    rest.iter()
                        .map(|s| match s.parse::<usize>() {
                            Ok(0) => {
                                Err(bad(format!("header line {line_no}: COUNT 0: a field has at least one value")))
                            }
                            Ok(c) => Ok(c),
                            Err(_) => {
                                Err(bad(format!("header line {line_no}: COUNT {} is not a whole number", token(s))))
                            }
                        })
                        .collect::<Result<Vec<_>>>()?,
                )
            }
            "WIDTH" => width = Some(num("WIDTH")?),
            "HEIGHT" => height = Some(num("HEIGHT")?),
            "POINTS" => points = Some(num("POINTS")?),
            "VIEWPOINT" => {
                for (k, v) in rest.iter().take(7).enumerate() {
                    viewpoint[k] = v.parse().map_err(|_| {
                        bad(format!("header line {line_no}: VIEWPOINT value {} is not a number", token(v)))
                    })?;
                }
            }
            "DATA" => {
                let encoding = match rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => PcdEncoding::Ascii,
                    Some("binary") => PcdEncoding::Binary,
                    Some("binary_compressed") => PcdEncoding::BinaryCompressed,
                    other => {
                        return Err(bad(format!(
                            "DATA '{}' is not ascii, binary or binary_compressed",
                            other.unwrap_or("")
                        )));
                    }
                };
                let names = names.ok_or_else(|| bad("no FIELDS line".into()))?;
                if names.is_empty() {
                    return Err(bad("the FIELDS line names no field".into()));
                }
                let sizes = sizes.ok_or_else(|| bad("no SIZE line".into()))?;
                let types = types.ok_or_else(|| bad("no TYPE line".into()))?;
                let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
                if sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
                    return Err(bad(format!(
                        "FIELDS has {} entries but SIZE {}, TYPE {}, COUNT {}",
                        names.len(),
                        sizes.len(),
                        types.len(),
                        counts.len()
                    )));
                }
                let mut fields = Vec::new();
                for i in 0..names.len() {
                    let ty = PcdType::parse(&types[i], &sizes[i]).ok_or_else(|| {
                        bad(format!(
                            "field '{}' has TYPE {} SIZE {}, which PCD does not define",
                            names[i], types[i], sizes[i]
                        ))
                    })?;
                    fields.push((names[i].clone(), ty, counts[i]));
                }
                let width = width.ok_or_else(|| bad("no WIDTH line".into()))?;
                let height = height.unwrap_or(1);
                let points = points.unwrap_or(width * height);
                if points != width * height {
                    return Err(bad(format!("POINTS {points} is not WIDTH {width} × HEIGHT {height}")));
                }
                return Ok(PcdHeader { fields, width, height, points, viewpoint, encoding, data_start: pos });
            }
            other => {
                return Err(bad(format!("header line {line_no}: unknown keyword {}", token(other))));
            }
        }
    }
}

fn decode_binary(ty: PcdType, b: &[u8]) -> Val {
    use PcdType::*;
    match ty {
        I1 => Val::I(b[0] as i8 as i64),
        I2 => Val::I(i16::from_le_bytes([b[0], b[1]]) as i64),
        I4 => Val::I(i32::from_le_bytes(b[..4].try_into().unwrap()) as i64),
        I8 => Val::I(i64::from_le_bytes(b[..8].try_into().unwrap())),
        U1 => Val::U(b[0] as u64),
        U2 => Val::U(u16::from_le_bytes([b[0], b[1]]) as u64),
        U4 => Val::U(u32::from_le_bytes(b[..4].try_into().unwrap()) as u64),
        U8 => Val::U(u64::from_le_bytes(b[..8].try_into().unwrap())),
        F4 => Val::F4(f32::from_le_bytes(b[..4].try_into().unwrap())),
        F8 => Val::F8(f64::from_le_bytes(b[..8].try_into().unwrap())),
    }
}

enum Val {
    I(i64),
    U(u64),
    F4(f32),
    F8(f64),
}

struct Column {
    name: String,
    ty: PcdType,
    count: usize,
    values: PcdValues,
}

impl Column {
    fn new(name: &str, ty: PcdType, count: usize, n: usize) -> Column {
        let cap = n * count;
        let values = match ty {
            PcdType::F4 => PcdValues::F4(Vec::with_capacity(cap)),
            PcdType::F8 => PcdValues::F8(Vec::with_capacity(cap)),
            PcdType::I1 | PcdType::I2 | PcdType::I4 | PcdType::I8 => PcdValues::Int(Vec::with_capacity(cap)),
            _ => PcdValues::UInt(Vec::with_capacity(cap)),
        };
        Column { name: name.to_string(), ty, count, values }
    }

    fn push(&mut self, v: Val) {
        match (&mut self.values, v) {
            (PcdValues::F4(c), Val::F4(v)) => c.push(v),
            (PcdValues::F8(c), Val::F8(v)) => c.push(v),
            (PcdValues::Int(c), Val::I(v)) => c.push(v),
            (PcdValues::UInt(c), Val::U(v)) => c.push(v),
            _ => unreachable!("value kinds follow the column type"),
        }
    }

    fn push_text(&mut self, tok: &str) -> std::result::Result<(), String> {
        let err = || format!("'{tok}' is not a {} value", self.ty.kind());
        match &mut self.values {
            // As PCL does, an F token is a float even for `rgb` (PCL writes packed colour
            // in ASCII as TYPE U, its bit pattern, which the UInt arm reads).
            PcdValues::F4(c) => c.push(parse_float(tok).ok_or_else(err)? as f32),
            PcdValues::F8(c) => c.push(parse_float(tok).ok_or_else(err)?),
            PcdValues::Int(c) => c.push(tok.parse().map_err(|_| err())?),
            PcdValues::UInt(c) => c.push(tok.parse().map_err(|_| err())?),
        }
        Ok(())
    }
}

fn parse_float(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" | "+nan" => Some(f64::NAN),
        "inf" | "+inf" => Some(f64::INFINITY),
        "-inf" => Some(f64::NEG_INFINITY),
        t => t.parse().ok(),
    }
}

/// Reads a PCD file.
pub fn read_pcd(path: &Path) -> Result<Pcd> {
    let bytes = std::fs::read(path).map_err(|e| IoError::os(path, e))?;
    parse_pcd(path, &bytes)
}

/// Reads only the header of a PCD file (for `ascdams check`).
pub fn read_pcd_header(path: &Path) -> Result<PcdHeader> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let mut buf = vec![0u8; 64 * 1024];
    let n = f.read(&mut buf).map_err(|e| IoError::os(path, e))?;
    parse_header(path, &buf[..n])
}

/// Refuses a binary PCD shorter than its header promises, from the file's size
/// alone (the other encodings' sizes are known only once decoded).
pub fn check_size(path: &Path, h: &PcdHeader) -> Result<()> {
    if h.encoding != PcdEncoding::Binary {
        return Ok(());
    }
    let len = std::fs::metadata(path).map_err(|e| IoError::os(path, e))?.len() as u128;
    let rec: u128 = h.fields.iter().map(|(_, ty, count)| ty.size() as u128 * *count as u128).sum();
    let want = h.data_start as u128 + rec * h.points as u128;
    if len < want {
        return Err(IoError::format(
            path,
            FMT,
            format!("truncated at byte {len} of {want} (POINTS {} × {rec} bytes after the header)", h.points),
        ));
    }
    Ok(())
}

/// Decodes a PCD file held in memory; `path` only names it in errors.
pub fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<Pcd> {
    let h = parse_header(path, bytes)?;
    let bad = |d: String| IoError::format(path, FMT, d);
    let n = h.points;
    let data = &bytes[h.data_start..];
    // every value takes a byte at least (a digit, or its binary size): a header that
    // declares more values than the data has bytes cannot be read, and is refused
    // before anything is allocated for it
    let per_point = h.fields.iter().try_fold(0usize, |a, (_, _, count)| a.checked_add(*count));
    let values = per_point.and_then(|v| v.checked_mul(n));
    let packed = h.encoding == PcdEncoding::BinaryCompressed;
    match values {
        Some(v) if packed || v <= data.len() => {}
        _ => {
            return Err(bad(format!(
                "the header declares {} points of {} values each, more than the {} bytes of data can hold",
                n,
                per_point.map_or("too many".to_string(), |v| v.to_string()),
                data.len()
            )));
        }
    }
    let rec = h.fields.iter().try_fold(0usize, |a, (_, ty, count)| a.checked_add(ty.size().checked_mul(*count)?));
    let Some(rec) = rec.filter(|r| r.checked_mul(n).is_some()) else {
        return Err(bad("the header's SIZE × COUNT × POINTS overflows".into()));
    };
    let mut cols: Vec<Column> = if packed {
        // a compressed block's size is known only once unpacked: grow as read
        h.fields.iter().map(|(name, ty, count)| Column::new(name, *ty, *count, 0)).collect()
    } else {
        h.fields.iter().map(|(name, ty, count)| Column::new(name, *ty, *count, n)).collect()
    };
    match h.encoding {
        PcdEncoding::Ascii => {
            let text = std::str::from_utf8(data).map_err(|_| bad("the ascii data is not text".into()))?;
            let mut read = 0;
            for (k, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') {
                    continue;
                }
                if read == n {
                    return Err(bad(format!("more data lines than POINTS {n} (data line {})", k + 1)));
                }
                let mut toks = line.split_whitespace();
                for c in cols.iter_mut() {
                    for _ in 0..c.count {
                        let tok = toks.next().ok_or_else(|| {
                            bad(format!(
                                "data line {} has too few values for the FIELDS (ran out at '{}')",
                                k + 1,
                                c.name
                            ))
                        })?;
                        c.push_text(tok).map_err(|e| bad(format!("data line {}, field '{}': {e}", k + 1, c.name)))?;
                    }
                }
                read += 1;
            }
            if read != n {
                return Err(bad(format!("POINTS says {n} but the data has {read} points")));
            }
        }
        PcdEncoding::Binary => {
            if data.len() < rec * n {
                return Err(bad(format!(
                    "the binary data holds {} bytes, {} short of POINTS {n} × {rec} bytes",
                    data.len(),
                    rec * n - data.len()
                )));
            }
            // bytes past POINTS × the record are allowed: PCL's own binary files carry them
            for p in data[..rec * n].chunks_exact(rec) {
                let mut at = 0;
                for c in cols.iter_mut() {
                    let s = c.ty.size();
                    for _ in 0..c.count {
                        c.push(decode_binary(c.ty, &p[at..at + s]));
                        at += s;
                    }
                }
            }
        }
        PcdEncoding::BinaryCompressed => {
            if data.len() < 8 {
                return Err(bad("binary_compressed data is shorter than its 8-byte size header".into()));
            }
            let csize = u32::from_le_bytes(data[0..4].try_into().unwrap()) as usize;
            let usize_ = u32::from_le_bytes(data[4..8].try_into().unwrap()) as usize;
            if usize_ != rec * n {
                return Err(bad(format!("binary_compressed data unpacks to {usize_} bytes, not POINTS {n} × {rec}")));
            }
            if data.len() < 8 + csize {
                return Err(bad(format!(
                    "binary_compressed data is {} bytes, its header says {csize}",
                    data.len() - 8
                )));
            }
            // LZF writes at most 264 bytes for a 3-byte back-reference: a block that
            // claims more is corrupt, and is not given the memory it claims
            if usize_ > csize.saturating_mul(LZF_MAX_RATIO).max(64) {
                return Err(bad(format!(
                    "corrupt LZF data: {csize} bytes cannot unpack to the {usize_} its header says"
                )));
            }
            let raw = if n == 0 {
                Vec::new()
            } else {
                lzf::decompress(&data[8..8 + csize], usize_).map_err(|e| bad(format!("corrupt LZF data: {e:?}")))?
            };
            if raw.len() != usize_ {
                return Err(bad(format!("LZF data unpacked to {} bytes, not {usize_}", raw.len())));
            }
            let mut at = 0;
            for c in cols.iter_mut() {
                let s = c.ty.size();
                let len = s * c.count * n;
                for v in raw[at..at + len].chunks_exact(s) {
                    c.push(decode_binary(c.ty, v));
                }
                at += len;
            }
        }
    }
    let fields = cols
        .into_iter()
        .filter(|c| c.name != "_")
        .map(|c| PcdField { name: c.name, ty: c.ty, count: c.count, values: c.values })
        .collect();
    Ok(Pcd {
        fields,
        width: h.width,
        height: h.height,
        points: n,
        viewpoint: h.viewpoint,
        encoding: h.encoding,
        trailing_bytes: if h.encoding == PcdEncoding::Binary { data.len() - rec * n } else { 0 },
    })
}

fn encode_binary(values: &PcdValues, ty: PcdType, i: usize, out: &mut Vec<u8>) {
    use PcdType::*;
    match (values, ty) {
        (PcdValues::F4(v), _) => out.extend_from_slice(&v[i].to_le_bytes()),
        (PcdValues::F8(v), _) => out.extend_from_slice(&v[i].to_le_bytes()),
        (PcdValues::Int(v), I1) => out.push(v[i] as i8 as u8),
        (PcdValues::Int(v), I2) => out.extend_from_slice(&(v[i] as i16).to_le_bytes()),
        (PcdValues::Int(v), I4) => out.extend_from_slice(&(v[i] as i32).to_le_bytes()),
        (PcdValues::Int(v), _) => out.extend_from_slice(&v[i].to_le_bytes()),
        (PcdValues::UInt(v), U1) => out.push(v[i] as u8),
        (PcdValues::UInt(v), U2) => out.extend_from_slice(&(v[i] as u16).to_le_bytes()),
        (PcdValues::UInt(v), U4) => out.extend_from_slice(&(v[i] as u32).to_le_bytes()),
        (PcdValues::UInt(v), _) => out.extend_from_slice(&v[i].to_le_bytes()),
    }
}

/// PCL writes a packed F4 `rgb`/`rgba` in ASCII as TYPE U holding its bits; so do we.
fn is_packed_colour_text(f: &PcdField, encoding: PcdEncoding) -> bool {
    encoding == PcdEncoding::Ascii && f.ty == PcdType::F4 && (f.name == "rgb" || f.name == "rgba")
}

fn text_value(values: &PcdValues, name: &str, i: usize) -> String {
    match values {
        PcdValues::F4(v) if name == "rgb" || name == "rgba" => v[i].to_bits().to_string(),
        PcdValues::F4(v) => v[i].to_string(),
        PcdValues::F8(v) => v[i].to_string(),
        PcdValues::Int(v) => v[i].to_string(),
        PcdValues::UInt(v) => v[i].to_string(),
    }
}

/// Encodes a PCD in memory.
pub fn encode_pcd(path: &Path, pcd: &Pcd) -> Result<Vec<u8>> {
    let n = pcd.points;
    for f in &pcd.fields {
        if f.values.len() != n * f.count {
            return Err(IoError::content(
                path,
                format!("field '{}' has {} values for {n} points × COUNT {}", f.name, f.values.len(), f.count),
            ));
        }
    }
    let join = |g: &dyn Fn(&PcdField) -> String| pcd.fields.iter().map(g).collect::<Vec<_>>().join(" ");
    let encoding = match pcd.encoding {
        PcdEncoding::Ascii => "ascii",
        PcdEncoding::Binary => "binary",
        PcdEncoding::BinaryCompressed => "binary_compressed",
    };
    let vp = pcd.viewpoint.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" ");
    let mut out = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT {}\nVIEWPOINT {vp}\nPOINTS {n}\nDATA {encoding}\n",
        join(&|f| f.name.clone()),
        join(&|f| f.ty.size().to_string()),
        join(&|f| if is_packed_colour_text(f, pcd.encoding) { "U".into() } else { f.ty.kind().to_string() }),
        join(&|f| f.count.to_string()),
        pcd.width,
        pcd.height,
    )
    .into_bytes();
    let rec = pcd.record_len();
    match pcd.encoding {
        PcdEncoding::Ascii => {
            for i in 0..n {
                let mut line = Vec::new();
                for f in &pcd.fields {
                    for c in 0..f.count {
                        line.push(text_value(&f.values, &f.name, i * f.count + c));
                    }
                }
                out.extend_from_slice(line.join(" ").as_bytes());
                out.push(b'\n');
            }
        }
        PcdEncoding::Binary => {
            out.reserve(rec * n);
            for i in 0..n {
                for f in &pcd.fields {
                    for c in 0..f.count {
                        encode_binary(&f.values, f.ty, i * f.count + c, &mut out);
                    }
                }
            }
        }
        PcdEncoding::BinaryCompressed => {
            let mut raw = Vec::with_capacity(rec * n);
            for f in &pcd.fields {
                for i in 0..n * f.count {
                    encode_binary(&f.values, f.ty, i, &mut raw);
                }
            }
            // LZF refuses data it cannot shrink; PCL stores such data as it is then too
            // (a literal-only LZF stream), which `lzf` cannot make, so fall back to binary.
            let packed = if raw.is_empty() { Ok(Vec::new()) } else { lzf::compress(&raw) };
            match packed {
                Ok(packed) => {
                    out.extend_from_slice(&(packed.len() as u32).to_le_bytes());
                    out.extend_from_slice(&(raw.len() as u32).to_le_bytes());
                    out.extend_from_slice(&packed);
                }
                Err(_) => {
                    let plain = Pcd { encoding: PcdEncoding::Binary, ..pcd.clone() };
                    return encode_pcd(path, &plain);
                }
            }
        }
    }
    Ok(out)
}

/// Writes a PCD file atomically.
pub fn write_pcd(path: &Path, pcd: &Pcd) -> Result<()> {
    let bytes = encode_pcd(path, pcd)?;
    atomic::write_atomic(path, |tmp| {
        let mut f = atomic::create(tmp)?;
        f.write_all(&bytes).and_then(|_| f.flush()).map_err(|e| IoError::os(tmp, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(encoding: PcdEncoding) -> Pcd {
        let n = 50;
        let mut pcd = Pcd::from_columns(
            vec![
                ("x".into(), PcdValues::F4((0..n).map(|i| i as f32 * 0.5).collect())),
                ("y".into(), PcdValues::F4((0..n).map(|i| -(i as f32)).collect())),
                ("z".into(), PcdValues::F4((0..n).map(|i| 100.0 + i as f32 * 0.01).collect())),
                ("intensity".into(), PcdValues::F4((0..n).map(|i| i as f32).collect())),
                (
                    "rgb".into(),
                    PcdValues::F4((0..n).map(|i| f32::from_bits(0xff00_0000 | (i as u32 * 5) << 16 | 0x80)).collect()),
                ),
                ("time".into(), PcdValues::F8((0..n).map(|i| 1_676_012_345.123456 + i as f64).collect())),
            ],
            encoding,
        );
        pcd.fields.push(PcdField {
            name: "normal".into(),
            ty: PcdType::I2,
            count: 3,
            values: PcdValues::Int((0..n as i64 * 3).map(|v| v - 70).collect()),
        });
        pcd
    }

    #[test]
    fn every_encoding_round_trips_exactly() {
        for enc in [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed] {
            let p = Path::new("mem.pcd");
            let pcd = sample(enc);
            let back = parse_pcd(p, &encode_pcd(p, &pcd).unwrap()).unwrap();
            // compare bit patterns so NaN-packed rgba counts as equal
            let bits = |f: &PcdField| match &f.values {
                PcdValues::F4(v) => v.iter().map(|x| x.to_bits() as u64).collect::<Vec<_>>(),
                PcdValues::F8(v) => v.iter().map(|x| x.to_bits()).collect(),
                PcdValues::Int(v) => v.iter().map(|&x| x as u64).collect(),
                PcdValues::UInt(v) => v.clone(),
            };
            for (a, b) in pcd.fields.iter().zip(&back.fields) {
                assert_eq!(a.name, b.name);
                assert_eq!(bits(a), bits(b), "{enc:?} field {}", a.name);
            }
            let cloud = back.to_cloud(p).unwrap();
            assert_eq!(cloud.rgb.as_ref().unwrap()[3], [15 * 257, 0, 0x80 * 257]);
            assert_eq!(cloud.time.as_ref().unwrap()[2], 1_676_012_347.123456);
        }
    }

    #[test]
    fn header_disagreements_are_named() {
        let p = Path::new("bad.pcd");
        let bytes = encode_pcd(p, &sample(PcdEncoding::Binary)).unwrap();
        let short = &bytes[..bytes.len() - 10];
        let e = parse_pcd(p, short).unwrap_err().to_string();
        assert!(e.contains("bad.pcd") && e.contains("short"), "{e}");

        let text = String::from_utf8_lossy(&encode_pcd(p, &sample(PcdEncoding::Ascii)).unwrap())
            .replace("POINTS 50", "POINTS 51");
        let e = parse_pcd(p, text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("POINTS"), "{e}");

        let mut c = encode_pcd(p, &sample(PcdEncoding::BinaryCompressed)).unwrap();
        let len = c.len();
        for b in &mut c[len - 40..] {
            *b ^= 0x5a;
        }
        assert!(parse_pcd(p, &c).is_err());
    }

    #[test]
    fn found_by_fuzzing_a_count_of_zero_is_refused() {
        // cargo fuzz (target pcd): COUNT 0 for x made a column of no values, indexed
        let p = Path::new("count0.pcd");
        let text = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 0 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n";
        let mut bytes = text.as_bytes().to_vec();
        bytes.extend_from_slice(&[0u8; 16]);
        let e = parse_pcd(p, &bytes).unwrap_err().to_string();
        assert!(e.contains("count0.pcd") && e.contains("COUNT 0"), "{e}");
        let crash = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pcd/fuzz_count_zero.pcd")).unwrap();
        assert!(parse_pcd(p, &crash).is_err());
    }

    #[test]
    fn found_by_fuzzing_a_header_of_no_fields_is_refused() {
        // cargo fuzz (target pcd): empty FIELDS, SIZE and TYPE made a record of 0 bytes
        let crash = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pcd/fuzz_no_fields.pcd")).unwrap();
        let e = parse_pcd(Path::new("none.pcd"), &crash).unwrap_err().to_string();
        assert!(e.contains("none.pcd"), "{e}");
        let text = "VERSION 0.7\nFIELDS\nSIZE\nTYPE\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\nabc";
        let e = parse_pcd(Path::new("none.pcd"), text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("names no field"), "{e}");
    }

    #[test]
    fn found_by_fuzzing_a_header_that_declares_more_than_the_data_holds_is_refused() {
        // cargo fuzz (target pcd): COUNT 37777777777777 aborted on allocating for it
        let crash = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pcd/fuzz_count_huge.pcd")).unwrap();
        let e = parse_pcd(Path::new("huge.pcd"), &crash).unwrap_err().to_string();
        assert!(e.contains("huge.pcd") && e.contains("more than the"), "{e}");
        // POINTS far beyond the data, and an LZF block claiming more than LZF can unpack
        let p = Path::new("big.pcd");
        let text = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4000000000\nHEIGHT 1\nPOINTS 4000000000\nDATA ascii\n1 2 3\n";
        assert!(parse_pcd(p, text.as_bytes()).unwrap_err().to_string().contains("more than the"));
        let mut c = b"VERSION 0.7\nFIELDS x\nSIZE 4\nTYPE F\nWIDTH 100000000\nHEIGHT 1\nPOINTS 100000000\nDATA binary_compressed\n".to_vec();
        c.extend_from_slice(&10u32.to_le_bytes());
        c.extend_from_slice(&400_000_000u32.to_le_bytes());
        c.extend_from_slice(&[0u8; 10]);
        let e = parse_pcd(p, &c).unwrap_err().to_string();
        assert!(e.contains("cannot unpack"), "{e}");
    }

    #[test]
    fn nan_points_are_dropped() {
        let p = Path::new("nan.pcd");
        let pcd = Pcd::from_columns(
            vec![
                ("x".into(), PcdValues::F4(vec![1.0, f32::NAN, 3.0])),
                ("y".into(), PcdValues::F4(vec![1.0, f32::NAN, 3.0])),
                ("z".into(), PcdValues::F4(vec![1.0, f32::NAN, 3.0])),
            ],
            PcdEncoding::Ascii,
        );
        let back = parse_pcd(p, &encode_pcd(p, &pcd).unwrap()).unwrap();
        assert_eq!(back.to_cloud(p).unwrap().xyz, vec![[1.0, 1.0, 1.0], [3.0, 3.0, 3.0]]);
    }
}
