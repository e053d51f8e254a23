//! LAS 1.2–1.4 and LAZ through `las-rs`.
//!
//! Reading keeps coordinates (as `f64`), intensity, RGB, GPS time and any Extra
//! Bytes attributes (`keyframe`, `unit` and named scalars written by this tool, or
//! another tool's extra dimensions, which become scalars). Writing always makes
//! LAS 1.4 so the CRS can be recorded as a WKT VLR (the only CRS form `las-rs`
//! writes, and the one PDAL, laspy and CloudCompare read), with a 1 mm scale and
//! an offset on a whole kilometre below the data, so UTM coordinates keep their
//! millimetres. The per-point attributes of [`PointCloud`] that LAS has no field
//! for are written as Extra Bytes with a descriptor VLR, so CloudCompare shows
//! them as scalar fields.

use super::{IoError, Result, atomic, extension};
use crate::cloud::{Bounds, PointCloud};
use ::las::{Builder, Color, Point, PointDataBuilder, Reader, Transform, Vector, Vlr, Writer};
use std::path::Path;

/// Millimetre resolution for stored coordinates.
pub const SCALE_M: f64 = 0.001;

/// A LAS/LAZ file read into memory.
#[derive(Debug, Clone)]
pub struct LasFile {
    pub cloud: PointCloud,
    /// The WKT CRS recorded in the file, if any.
    pub crs_wkt: Option<String>,
    pub version: (u8, u8),
    pub point_format: u8,
}

/// Header facts, read without reading the points.
#[derive(Debug, Clone)]
pub struct LasSummary {
    pub points: u64,
    pub bounds: Option<Bounds>,
    pub version: (u8, u8),
    pub point_format: u8,
    pub compressed: bool,
    pub crs_wkt: Option<String>,
}

fn las_err(path: &Path) -> impl FnOnce(::las::Error) -> IoError + '_ {
    move |source| IoError::Las { path: path.to_path_buf(), source }
}

fn wkt_of(header: &::las::Header) -> Option<String> {
    header.get_wkt_crs_bytes().map(|b| String::from_utf8_lossy(b).trim_end_matches('\0').trim().to_string())
}

/// Refuses a file shorter than its header promises: the point records of a LAS,
/// the chunk table of a LAZ (which LAZ writers put after the last chunk).
fn check_length(path: &Path) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let len = f.metadata().map_err(|e| IoError::os(path, e))?.len();
    let raw = ::las::raw::Header::read_from(&mut f).map_err(las_err(path))?;
    let points = raw.large_file.map_or(raw.number_of_point_records as u64, |l| l.number_of_point_records);
    let start = raw.offset_to_point_data as u64;
    let compressed = raw.point_data_record_format & 0x80 != 0 || raw.point_data_record_format & 0x40 != 0;
    let truncated = |want: u64, what: &str| {
        Err(IoError::format(path, "LAS", format!("truncated at byte {len} of at least {want} ({what})")))
    };
    if !compressed {
        let want = start + points * raw.point_data_record_length as u64;
        return if len < want {
            truncated(want, &format!("{points} points of {} bytes", raw.point_data_record_length))
        } else {
            Ok(())
        };
    }
    if len < start + 8 {
        return truncated(start + 8, "the LAZ chunk table's offset");
    }
    f.seek(SeekFrom::Start(start)).map_err(|e| IoError::os(path, e))?;
    let mut at = [0u8; 8];
    f.read_exact(&mut at).map_err(|e| IoError::os(path, e))?;
    let table = i64::from_le_bytes(at);
    // -1: a writer that could not seek back; the table is then found at the end
    if points > 0 && table != -1 && (table < 0 || table as u64 + 8 > len) {
        return truncated(table.max(0) as u64 + 8, "the LAZ chunk table after the last chunk");
    }
    Ok(())
}

/// Reads the header only: point count, bounds, version, format and CRS; and
/// refuses a file shorter than the header promises.
pub fn summarize_las(path: &Path) -> Result<LasSummary> {
    check_length(path)?;
    let reader = Reader::from_path(path).map_err(las_err(path))?;
    let h = reader.header();
    let b = h.bounds();
    let points = h.number_of_points();
    Ok(LasSummary {
        points,
        bounds: (points > 0).then_some(Bounds { min: [b.min.x, b.min.y, b.min.z], max: [b.max.x, b.max.y, b.max.z] }),
        version: h.version().into(),
        point_format: h.point_format().to_u8().map_err(las_err(path))?,
        compressed: h.point_format().is_compressed,
        crs_wkt: wkt_of(h),
    })
}

/// An Extra Bytes attribute (LAS 1.4 R15, section 2.5 of the VLR table).
#[derive(Debug, Clone, PartialEq)]
struct ExtraDim {
    name: String,
    data_type: u8,
    scale: Option<f64>,
    offset: Option<f64>,
}

impl ExtraDim {
    fn size(&self) -> Option<usize> {
        Some(match self.data_type {
            1 | 2 => 1,
            3 | 4 => 2,
            5 | 6 | 9 => 4,
            7 | 8 | 10 => 8,
            _ => return None,
        })
    }

    fn decode(&self, b: &[u8]) -> f64 {
        let raw = match self.data_type {
            1 => b[0] as f64,
            2 => b[0] as i8 as f64,
            3 => u16::from_le_bytes([b[0], b[1]]) as f64,
            4 => i16::from_le_bytes([b[0], b[1]]) as f64,
            5 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            6 => i32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            7 => u64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            8 => i64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            9 => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            _ => f64::from_le_bytes(b[..8].try_into().unwrap()),
        };
        raw * self.scale.unwrap_or(1.0) + self.offset.unwrap_or(0.0)
    }

    fn descriptor(&self) -> [u8; 192] {
        let mut d = [0u8; 192];
        d[2] = self.data_type;
        let name = self.name.as_bytes();
        let n = name.len().min(32);
        d[4..4 + n].copy_from_slice(&name[..n]);
        let desc = b"written by ascdams";
        d[160..160 + desc.len()].copy_from_slice(desc);
        d
    }

    fn parse_vlr(data: &[u8]) -> Vec<ExtraDim> {
        data.chunks_exact(192)
            .map(|d| {
                let options = d[3];
                let name_end = d[4..36].iter().position(|&c| c == 0).unwrap_or(32);
                let f = |at: usize| f64::from_le_bytes(d[at..at + 8].try_into().unwrap());
                ExtraDim {
                    name: String::from_utf8_lossy(&d[4..4 + name_end]).into_owned(),
                    data_type: d[2],
                    scale: (options & 8 != 0).then(|| f(112)),
                    offset: (options & 16 != 0).then(|| f(136)),
                }
            })
            .collect()
    }
}

/// Where the fields this module reads and writes lie in a point record (LAS 1.4
/// R15, tables 7–17): the fixed 20 bytes of formats 0–5 or 22 of formats 6–10, then
/// GPS time, colour, NIR and the waveform packet, each where the format has it, then
/// the Extra Bytes. `las-rs` keeps its own table private; the unit test
/// `layout_matches_las_rs` holds this one to its column readers for every format.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    record_len: usize,
    gps_time: Option<usize>,
    rgb: Option<usize>,
    nir: Option<usize>,
    /// The first Extra Byte.
    extra: usize,
}

impl Layout {
    fn of(format: &::las::point::Format) -> Layout {
        let mut at = if format.is_extended { 22 } else { 20 };
        let mut field = |has: bool, size: usize| {
            has.then(|| {
                at += size;
                at - size
            })
        };
        let gps_time = field(format.has_gps_time, 8);
        let rgb = field(format.has_color, 6);
        let nir = field(format.has_nir, 2);
        field(format.has_waveform, 29);
        Layout { record_len: at + format.extra_bytes as usize, gps_time, rgb, nir, extra: at }
    }
}

fn u16_at(r: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([r[at], r[at + 1]])
}

fn i32_at(r: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(r[at..at + 4].try_into().expect("4 bytes"))
}

fn f64_at(r: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(r[at..at + 8].try_into().expect("8 bytes"))
}

/// Which of a file's attributes to read besides the coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fields {
    pub intensity: bool,
    pub rgb: bool,
    pub time: bool,
    /// The Extra Bytes attributes (`keyframe`, `unit`, scalars).
    pub extra: bool,
}

impl Fields {
    /// Every attribute a [`PointCloud`] keeps.
    pub const ALL: Fields = Fields { intensity: true, rgb: true, time: true, extra: true };
    /// The coordinates alone.
    pub const XYZ: Fields = Fields { intensity: false, rgb: false, time: false, extra: false };
}

/// Reads a whole LAS or LAZ file, every attribute.
pub fn read_las(path: &Path) -> Result<LasFile> {
    read_las_fields(path, Fields::ALL)
}

/// Reads a whole LAS or LAZ file, the coordinates and the attributes of `fields`.
/// A LAZ file's chunks are decompressed in parallel, each straight into its part of
/// the cloud's columns (the records of one chunk at a time, in the cache), and in
/// the layered point formats (6–10) the layers of attributes not asked for are
/// skipped, not decompressed. A LAS file's records are decoded in parallel.
pub fn read_las_fields(path: &Path, fields: Fields) -> Result<LasFile> {
    use rayon::prelude::*;
    check_length(path)?;
    let mut file = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| IoError::os(path, e))?);
    let header = ::las::Header::new(&mut file).map_err(las_err(path))?;
    let n = usize::try_from(header.number_of_points()).map_err(|_| promises_more(path, header.number_of_points())())?;
    let decoder = Decoder::new(&header, fields);
    let rec = decoder.layout.record_len;
    let mut columns = Columns::new(&decoder, n);
    if header.point_format().is_compressed {
        let vlr = header.laz_vlr().map_err(las_err(path))?;
        let laz_err = |e: ::laz::LasZipError| las_err(path)(e.into());
        if vlr.items_size() as usize != rec {
            let why = format!("its LAZ items make {}-byte records, its header {rec}", vlr.items_size());
            return Err(IoError::format(path, "LAZ", why));
        }
        let mut table: Vec<::laz::laszip::ChunkTableEntry> =
            ::laz::laszip::ChunkTable::read_from(&mut file, &vlr).map_err(laz_err)?.as_ref().to_vec();
        // the chunks that hold the header's points (a table of fixed-size chunks
        // gives its last one the full size)
        let mut left = n as u64;
        for e in table.iter_mut() {
            e.point_count = e.point_count.min(left);
            left -= e.point_count;
        }
        if left > 0 {
            return Err(promises_more(path, n as u64)());
        }
        let used = table.iter().position(|e| e.point_count == 0).unwrap_or(table.len());
        table.truncate(used);
        let size: u64 = table.iter().map(|e| e.byte_count).sum();
        let mut compressed = vec![0u8; usize::try_from(size).map_err(|_| promises_more(path, n as u64)())?];
        {
            use std::io::Read;
            file.read_exact(&mut compressed).map_err(|e| match e.kind() {
                std::io::ErrorKind::UnexpectedEof => promises_more(path, n as u64)(),
                _ => IoError::os(path, e),
            })?;
        }
        let selection = selection(fields);
        let counts: Vec<usize> = table.iter().map(|e| e.point_count as usize).collect();
        let mut at = 0usize;
        let jobs: Vec<(&[u8], ::laz::laszip::ChunkTableEntry, Part)> = table
            .iter()
            .zip(columns.parts(&counts))
            .map(|(e, part)| {
                let bytes = &compressed[at..at + e.byte_count as usize];
                at += e.byte_count as usize;
                (bytes, *e, part)
            })
            .collect();
        jobs.into_par_iter().try_for_each_init(Vec::new, |buf, (bytes, e, part)| {
            buf.clear();
            buf.resize(e.point_count as usize * rec, 0);
            ::laz::par_decompress_selective(bytes, &mut buf[..], &vlr, &[e], selection).map_err(laz_err)?;
            decoder.fill(buf, part);
            Ok::<(), IoError>(())
        })?;
    } else {
        let mut bytes = vec![0u8; n.checked_mul(rec).ok_or_else(promises_more(path, n as u64))?];
        use std::io::Read;
        file.read_exact(&mut bytes).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => promises_more(path, n as u64)(),
            _ => IoError::os(path, e),
        })?;
        const PART: usize = 1 << 16;
        let counts: Vec<usize> = (0..n).step_by(PART).map(|s| PART.min(n - s)).collect();
        bytes.par_chunks(PART * rec).zip(columns.parts(&counts)).for_each(|(b, part)| decoder.fill(b, part));
    }
    Ok(LasFile {
        cloud: columns.into_cloud(&decoder),
        crs_wkt: wkt_of(&header),
        version: header.version().into(),
        point_format: header.point_format().to_u8().map_err(las_err(path))?,
    })
}

/// How a file's records become a cloud's columns: where each attribute asked for
/// lies in a record, and the Extra Bytes attributes to keep.
struct Decoder {
    t: Vector<Transform>,
    layout: Layout,
    intensity: bool,
    rgb: Option<usize>,
    time: Option<usize>,
    /// Integer attributes (`keyframe`, `unit`) and scalars, each with its first byte.
    u32s: Vec<(ExtraDim, usize)>,
    f64s: Vec<(ExtraDim, usize)>,
}

impl Decoder {
    fn new(header: &::las::Header, fields: Fields) -> Decoder {
        let layout = Layout::of(header.point_format());
        let (mut u32s, mut f64s) = (Vec::new(), Vec::new());
        if fields.extra && layout.extra < layout.record_len {
            let dims = header
                .all_vlrs()
                .find(|v| v.user_id.trim_end_matches('\0') == "LASF_Spec" && v.record_id == 4)
                .map(|v| ExtraDim::parse_vlr(&v.data))
                .unwrap_or_default();
            let mut at = layout.extra;
            for dim in dims {
                let Some(size) = dim.size() else { break };
                if at + size > layout.record_len {
                    break;
                }
                if matches!(dim.name.as_str(), "keyframe" | "unit") {
                    u32s.push((dim, at))
                } else {
                    f64s.push((dim, at))
                }
                at += size;
            }
        }
        Decoder {
            t: *header.transforms(),
            layout,
            intensity: fields.intensity,
            rgb: layout.rgb.filter(|_| fields.rgb),
            time: layout.gps_time.filter(|_| fields.time),
            u32s,
            f64s,
        }
    }

    /// Decodes `records` into `part`, whose columns hold as many points (or none,
    /// for an attribute not read).
    fn fill(&self, records: &[u8], part: Part) {
        let rs = || records.chunks_exact(self.layout.record_len);
        let t = &self.t;
        for (p, r) in part.xyz.iter_mut().zip(rs()) {
            *p = [t.x.direct(i32_at(r, 0)), t.y.direct(i32_at(r, 4)), t.z.direct(i32_at(r, 8))];
        }
        for (v, r) in part.intensity.iter_mut().zip(rs()) {
            *v = u16_at(r, 12);
        }
        if let Some(c) = self.rgb {
            for (v, r) in part.rgb.iter_mut().zip(rs()) {
                *v = [u16_at(r, c), u16_at(r, c + 2), u16_at(r, c + 4)];
            }
        }
        if let Some(g) = self.time {
            for (v, r) in part.time.iter_mut().zip(rs()) {
                *v = f64_at(r, g);
            }
        }
        for ((dim, at), col) in self.u32s.iter().zip(part.u32s) {
            let size = dim.size().expect("a known type");
            for (v, r) in col.iter_mut().zip(rs()) {
                *v = dim.decode(&r[*at..at + size]) as u32;
            }
        }
        for ((dim, at), col) in self.f64s.iter().zip(part.f64s) {
            let size = dim.size().expect("a known type");
            for (v, r) in col.iter_mut().zip(rs()) {
                *v = dim.decode(&r[*at..at + size]);
            }
        }
    }
}

/// The columns a [`Decoder`] fills, empty for the attributes it does not read.
struct Columns {
    xyz: Vec<[f64; 3]>,
    intensity: Vec<u16>,
    rgb: Vec<[u16; 3]>,
    time: Vec<f64>,
    u32s: Vec<Vec<u32>>,
    f64s: Vec<Vec<f64>>,
}

/// Consecutive points' share of [`Columns`].
struct Part<'a> {
    xyz: &'a mut [[f64; 3]],
    intensity: &'a mut [u16],
    rgb: &'a mut [[u16; 3]],
    time: &'a mut [f64],
    u32s: Vec<&'a mut [u32]>,
    f64s: Vec<&'a mut [f64]>,
}

/// `v` cut into consecutive slices of `counts` (all empty where `v` is).
fn cut<'a, T>(mut v: &'a mut [T], counts: &[usize]) -> Vec<&'a mut [T]> {
    counts
        .iter()
        .map(|&c| {
            let k = c.min(v.len());
            let (head, tail) = std::mem::take(&mut v).split_at_mut(k);
            v = tail;
            head
        })
        .collect()
}

impl Columns {
    fn new(d: &Decoder, n: usize) -> Columns {
        let len = |read: bool| if read { n } else { 0 };
        Columns {
            xyz: vec![[0.0; 3]; n],
            intensity: vec![0; len(d.intensity)],
            rgb: vec![[0; 3]; len(d.rgb.is_some())],
            time: vec![0.0; len(d.time.is_some())],
            u32s: d.u32s.iter().map(|_| vec![0; n]).collect(),
            f64s: d.f64s.iter().map(|_| vec![0.0; n]).collect(),
        }
    }

    /// The columns cut into parts of `counts` points.
    fn parts(&mut self, counts: &[usize]) -> Vec<Part<'_>> {
        let mut xyz = cut(&mut self.xyz, counts).into_iter();
        let mut intensity = cut(&mut self.intensity, counts).into_iter();
        let mut rgb = cut(&mut self.rgb, counts).into_iter();
        let mut time = cut(&mut self.time, counts).into_iter();
        let mut u32s: Vec<_> = self.u32s.iter_mut().map(|c| cut(c, counts).into_iter()).collect();
        let mut f64s: Vec<_> = self.f64s.iter_mut().map(|c| cut(c, counts).into_iter()).collect();
        counts
            .iter()
            .map(|_| Part {
                xyz: xyz.next().expect("a part"),
                intensity: intensity.next().expect("a part"),
                rgb: rgb.next().expect("a part"),
                time: time.next().expect("a part"),
                u32s: u32s.iter_mut().map(|c| c.next().expect("a part")).collect(),
                f64s: f64s.iter_mut().map(|c| c.next().expect("a part")).collect(),
            })
            .collect()
    }

    fn into_cloud(self, d: &Decoder) -> PointCloud {
        let mut cloud = PointCloud::from_xyz(self.xyz);
        cloud.intensity = d.intensity.then_some(self.intensity);
        cloud.rgb = d.rgb.map(|_| self.rgb);
        cloud.time = d.time.map(|_| self.time);
        for ((dim, _), v) in d.u32s.iter().zip(self.u32s) {
            if dim.name == "keyframe" {
                cloud.keyframe = Some(v);
            } else {
                cloud.unit = Some(v);
            }
        }
        for ((dim, _), v) in d.f64s.iter().zip(self.f64s) {
            cloud.scalars.insert(dim.name.clone(), v);
        }
        cloud
    }
}

/// The LAZ layers to decompress for `fields` (where the point format allows): never
/// those of the attributes a [`PointCloud`] does not keep.
fn selection(fields: Fields) -> ::laz::DecompressionSelection {
    let mut selection = ::laz::DecompressionSelection::all();
    if !fields.intensity {
        selection = selection.skip_intensity();
    }
    if !fields.rgb {
        selection = selection.skip_rgb();
    }
    if !fields.time {
        selection = selection.skip_gps_time();
    }
    if !fields.extra {
        selection = selection.skip_extra_bytes();
    }
    // what a cloud does not keep
    selection = selection.skip_classification().skip_flags().skip_scan_angle().skip_user_data();
    selection.skip_point_source_id().skip_nir().skip_wavepacket()
}

/// The point records of an open LAS or LAZ file, read in order.
enum Records {
    Plain(std::io::BufReader<std::fs::File>),
    Laz(Box<::laz::ParLasZipDecompressor<std::io::BufReader<std::fs::File>>>),
}

impl Records {
    /// Opens `path` at its first record: its header, and the records to come. For
    /// a LAZ, the fields `fields` leaves out are not decompressed where the point
    /// format allows (their bytes are left zero).
    fn open(path: &Path, fields: Fields) -> Result<(::las::Header, Records)> {
        let mut file = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| IoError::os(path, e))?);
        let header = ::las::Header::new(&mut file).map_err(las_err(path))?;
        if !header.point_format().is_compressed {
            // the header leaves the file at the first record
            return Ok((header, Records::Plain(file)));
        }
        let selection = selection(fields);
        let vlr = header.laz_vlr().map_err(las_err(path))?;
        let d = ::laz::ParLasZipDecompressor::selective(file, vlr, selection).map_err(|e| las_err(path)(e.into()))?;
        Ok((header, Records::Laz(Box::new(d))))
    }

    /// Fills `bytes` with the next records (LAZ chunks decompressed in parallel).
    fn read(&mut self, path: &Path, bytes: &mut [u8], short: impl Fn() -> IoError) -> Result<()> {
        match self {
            Records::Plain(file) => {
                use std::io::Read;
                file.read_exact(bytes).map_err(|e| match e.kind() {
                    std::io::ErrorKind::UnexpectedEof => short(),
                    _ => IoError::os(path, e),
                })
            }
            Records::Laz(d) => d.decompress_many(bytes).map_err(|e| las_err(path)(e.into())),
        }
    }
}

/// The error of a header that promises more points than the file holds.
fn promises_more(path: &Path, n: u64) -> impl Fn() -> IoError + '_ {
    move || IoError::format(path, "LAS", format!("header promises {n} points, more than the file holds (truncated?)"))
}

/// What a streamed read hands each batch of coordinates to.
pub type EachBatch<'a> = dyn FnMut(&[[f64; 3]]) -> Result<()> + 'a;

/// Reads the coordinates of a LAS or LAZ file `batch` points at a time, handing
/// each batch to `each` in file order: a file of any size in the memory of one
/// batch (its header's facts: [`summarize_las`]).
pub fn stream_xyz(path: &Path, batch: usize, each: &mut EachBatch) -> Result<()> {
    use rayon::prelude::*;
    check_length(path)?;
    let (header, mut records) = Records::open(path, Fields::XYZ)?;
    let n = header.number_of_points();
    let rec = Layout::of(header.point_format()).record_len;
    let t = *header.transforms();
    let batch = batch.max(1) as u64;
    let mut bytes = Vec::new();
    let mut left = n;
    while left > 0 {
        let k = left.min(batch) as usize;
        bytes.resize(k * rec, 0);
        records.read(path, &mut bytes, promises_more(path, n))?;
        let xyz: Vec<[f64; 3]> = bytes
            .par_chunks_exact(rec)
            .map(|r| [t.x.direct(i32_at(r, 0)), t.y.direct(i32_at(r, 4)), t.z.direct(i32_at(r, 8))])
            .collect();
        each(&xyz)?;
        left -= k as u64;
    }
    Ok(())
}

/// How to write a LAS/LAZ file.
#[derive(Debug, Clone, Default)]
pub struct LasWriteOptions {
    /// LAS point format (0–10); by default 7 with colour, 6 without.
    pub point_format: Option<u8>,
    /// CRS to record, as WKT.
    pub crs_wkt: Option<String>,
}

/// Points encoded per batch when writing (bounds the memory of the encoder).
const BATCH: usize = 1 << 20;

/// The transforms [`write_las`] stores coordinates with: millimetres, from offsets
/// at the whole kilometre below the points.
fn transforms_of(xyz: &[[f64; 3]]) -> Vector<Transform> {
    let t = |k: usize| {
        let min = xyz.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
        let offset = if min.is_finite() { (min / 1000.0).floor() * 1000.0 } else { 0.0 };
        Transform { scale: SCALE_M, offset }
    };
    Vector { x: t(0), y: t(1), z: t(2) }
}

/// The coordinates as a product [`write_las`] writes of them stores them, and
/// [`read_las_fields`] reads them back (to the millimetre): what a later stage would
/// read from the file, without reading it. `None` where the file could not hold them.
pub fn stored_xyz(xyz: &[[f64; 3]]) -> Option<Vec<[f64; 3]>> {
    use rayon::prelude::*;
    let t = transforms_of(xyz);
    let round = |t: &Transform, v: f64| t.inverse(v).ok().map(|i| t.direct(i));
    xyz.par_iter().map(|p| Some([round(&t.x, p[0])?, round(&t.y, p[1])?, round(&t.z, p[2])?])).collect()
}

/// Writes `cloud` as LAS 1.4, compressed when `path` ends in `.laz`, atomically.
pub fn write_las(path: &Path, cloud: &PointCloud, opts: &LasWriteOptions) -> Result<()> {
    cloud.validate().map_err(|d| IoError::content(path, format!("cannot write this cloud: {d}")))?;
    let compressed = match extension(path).as_str() {
        "laz" => true,
        "las" => false,
        other => {
            return Err(IoError::content(path, format!("a LAS product must end in .las or .laz, not '.{other}'")));
        }
    };
    let n_format = opts.point_format.unwrap_or(if cloud.rgb.is_some() { 7 } else { 6 });
    let mut format = ::las::point::Format::new(n_format).map_err(las_err(path))?;
    format.is_compressed = compressed;

    // the Extra Bytes columns, in the order of their descriptors
    let mut dims: Vec<(ExtraDim, Column)> = Vec::new();
    if let Some(k) = &cloud.keyframe {
        dims.push((ExtraDim { name: "keyframe".into(), data_type: 5, scale: None, offset: None }, Column::U32(k)));
    }
    if let Some(u) = &cloud.unit {
        dims.push((ExtraDim { name: "unit".into(), data_type: 5, scale: None, offset: None }, Column::U32(u)));
    }
    for (name, v) in &cloud.scalars {
        dims.push((ExtraDim { name: name.clone(), data_type: 10, scale: None, offset: None }, Column::F64(v)));
    }
    format.extra_bytes = dims.iter().map(|(d, _)| d.size().unwrap() as u16).sum();

    let mut builder = Builder::from((1, 4));
    builder.point_format = format;
    builder.generating_software = format!("ascdams {}", env!("CARGO_PKG_VERSION"));
    builder.system_identifier = "ascdams".into();
    // no creation date: the same inputs must give the same bytes
    builder.date = None;
    builder.transforms = transforms_of(&cloud.xyz);
    if !dims.is_empty() {
        builder.vlrs.push(Vlr {
            user_id: "LASF_Spec".into(),
            record_id: 4,
            description: "Extra Bytes".into(),
            data: dims.iter().flat_map(|(d, _)| d.descriptor()).collect(),
        });
    }
    let mut header = builder.into_header().map_err(las_err(path))?;
    if let Some(wkt) = &opts.crs_wkt {
        header.set_wkt_crs(wkt.as_bytes().to_vec()).map_err(las_err(path))?;
    }

    atomic::write_atomic(path, |tmp| {
        let sink = Sink::new(atomic::create(tmp)?);
        let failed = sink.error.clone();
        let os_err = |path: &Path| {
            let e = failed.lock().expect("the sink's error").take();
            e.map(|e| IoError::os(path, e))
        };
        let mut writer = Writer::new(sink, header.clone()).map_err(las_err(path))?;
        let encoder = Encoder::new(writer.header(), cloud, &dims).map_err(las_err(path))?;
        for start in (0..cloud.len()).step_by(BATCH) {
            let end = (start + BATCH).min(cloud.len());
            let data = encoder.encode(start..end).map_err(las_err(path))?;
            writer.write_points(&data).map_err(las_err(path))?;
            if let Some(e) = os_err(path) {
                return Err(e);
            }
        }
        writer.close().map_err(las_err(path))?;
        let mut sink = writer.into_inner().map_err(las_err(path))?;
        use std::io::Write;
        let flushed = sink.flush();
        if let Some(e) = os_err(path) {
            return Err(e);
        }
        flushed.map_err(|e| IoError::os(path, e))
    })
}

/// An Extra Bytes column of a cloud being written.
enum Column<'a> {
    U32(&'a [u32]),
    F64(&'a [f64]),
}

/// Encodes a cloud's points into LAS records, in parallel and straight into the
/// bytes the LAZ compressor takes. Each record starts as a copy of one that
/// `las-rs` encoded (a single return, no classification, zero scan angle), so the
/// fields this tool does not keep read as they always have.
struct Encoder<'a> {
    cloud: &'a PointCloud,
    dims: &'a [(ExtraDim, Column<'a>)],
    layout: Layout,
    template: Vec<u8>,
    format: ::las::point::Format,
    transforms: Vector<Transform>,
}

impl<'a> Encoder<'a> {
    fn new(header: &::las::Header, cloud: &'a PointCloud, dims: &'a [(ExtraDim, Column<'a>)]) -> ::las::Result<Self> {
        let format = *header.point_format();
        let layout = Layout::of(&format);
        let t = header.transforms();
        // at the offsets, which any transform can encode; overwritten anyway
        let blank = Point {
            x: t.x.offset,
            y: t.y.offset,
            z: t.z.offset,
            return_number: 1,
            number_of_returns: 1,
            gps_time: format.has_gps_time.then_some(0.0),
            color: format.has_color.then(|| Color::new(0, 0, 0)),
            nir: format.has_nir.then_some(0),
            waveform: format.has_waveform.then(Default::default),
            extra_bytes: vec![0; format.extra_bytes as usize],
            ..Default::default()
        };
        let template = PointDataBuilder::new().for_header(header).build_from_points([blank])?.raw_bytes().to_vec();
        debug_assert_eq!(template.len(), layout.record_len);
        Ok(Encoder { cloud, dims, layout, template, format, transforms: *header.transforms() })
    }

    fn encode(&self, range: std::ops::Range<usize>) -> ::las::Result<::las::PointData> {
        use rayon::prelude::*;
        let (c, l, t) = (self.cloud, self.layout, self.transforms);
        let mut bytes = self.template.repeat(range.len());
        bytes.par_chunks_exact_mut(l.record_len).zip(range).try_for_each(|(r, i)| -> ::las::Result<()> {
            let p = c.xyz[i];
            r[0..4].copy_from_slice(&t.x.inverse(p[0])?.to_le_bytes());
            r[4..8].copy_from_slice(&t.y.inverse(p[1])?.to_le_bytes());
            r[8..12].copy_from_slice(&t.z.inverse(p[2])?.to_le_bytes());
            if let Some(v) = &c.intensity {
                r[12..14].copy_from_slice(&v[i].to_le_bytes());
            }
            if let (Some(g), Some(v)) = (l.gps_time, &c.time) {
                r[g..g + 8].copy_from_slice(&v[i].to_le_bytes());
            }
            if let (Some(at), Some(v)) = (l.rgb, &c.rgb) {
                for (k, channel) in v[i].iter().enumerate() {
                    r[at + 2 * k..at + 2 * k + 2].copy_from_slice(&channel.to_le_bytes());
                }
            }
            let mut at = l.extra;
            for (d, column) in self.dims {
                let size = d.size().expect("a written type");
                match column {
                    Column::U32(v) => r[at..at + size].copy_from_slice(&v[i].to_le_bytes()),
                    Column::F64(v) => r[at..at + size].copy_from_slice(&v[i].to_le_bytes()),
                }
                at += size;
            }
            Ok(())
        })?;
        PointDataBuilder::new().with_format(self.format).with_transforms(self.transforms).build_from_bytes(bytes)
    }
}

/// The file a LAS writer writes through. `las-rs` panics when a writer it has
/// not closed is dropped and closing fails (a full disk): so the first I/O error
/// is kept here and every later write, seek and flush succeeds without effect;
/// the writer closes cleanly, and the kept error is returned naming the product.
struct Sink {
    file: Option<std::io::BufWriter<std::fs::File>>,
    error: std::sync::Arc<std::sync::Mutex<Option<std::io::Error>>>,
}

impl Sink {
    fn new(file: std::io::BufWriter<std::fs::File>) -> Sink {
        Sink { file: Some(file), error: Default::default() }
    }

    fn run<T>(&mut self, op: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<T>, idle: T) -> T {
        let Some(f) = self.file.as_mut() else { return idle };
        match op(f) {
            Ok(v) => v,
            Err(e) => {
                *self.error.lock().expect("the sink's error") = Some(e);
                // the buffered bytes are dropped with the file, unwritten
                if let Some(f) = self.file.take() {
                    let (file, _) = f.into_parts();
                    drop(file);
                }
                idle
            }
        }
    }
}

impl std::io::Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        Ok(self.run(|f| f.write(buf), buf.len()))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.run(|f| f.flush(), ());
        Ok(())
    }
}

impl std::io::Seek for Sink {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        Ok(self.run(|f| f.seek(to), 0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn utm_cloud(n: usize) -> PointCloud {
        let xyz = (0..n)
            .map(|i| {
                let t = i as f64;
                [452_000.0 + t * 0.1234567, 3_430_000.0 + t * 0.0456789, 1600.0 + (t * 0.37).sin() * 30.0]
            })
            .collect();
        let mut c = PointCloud::from_xyz(xyz);
        c.rgb = Some((0..n).map(|i| [(i * 7 % 65536) as u16, (i * 13 % 65536) as u16, 65535]).collect());
        c.intensity = Some((0..n).map(|i| (i % 1000) as u16).collect());
        c.time = Some((0..n).map(|i| 1_676_000_000.0 + i as f64 * 0.001).collect());
        c
    }

    #[test]
    fn layout_matches_las_rs() {
        for n in 0..=10u8 {
            let mut format = ::las::point::Format::new(n).unwrap();
            format.extra_bytes = 12;
            let point = Point {
                x: 1.0,
                y: 2.0,
                z: 3.0,
                intensity: 4321,
                return_number: 1,
                number_of_returns: 1,
                gps_time: format.has_gps_time.then_some(12345.678),
                color: format.has_color.then(|| Color::new(11, 22, 33)),
                nir: format.has_nir.then_some(44),
                waveform: format.has_waveform.then(Default::default),
                extra_bytes: (1..=12).collect(),
                ..Default::default()
            };
            let data = PointDataBuilder::new().with_format(format).build_from_points([point]).unwrap();
            let l = Layout::of(&format);
            let r = data.raw_bytes();
            assert_eq!(l.record_len, data.record_len(), "format {n}");
            assert_eq!(u16_at(r, 12), 4321, "format {n}");
            assert_eq!(l.gps_time.map(|g| f64_at(r, g)), data.gps_time().map(|mut t| t.next().unwrap()), "format {n}");
            let rgb = l.rgb.map(|c| (u16_at(r, c), u16_at(r, c + 2), u16_at(r, c + 4)));
            assert_eq!(rgb, data.rgb().map(|mut c| c.next().unwrap()), "format {n}");
            assert_eq!(l.nir.map(|c| u16_at(r, c)), data.nir().map(|mut c| c.next().unwrap()), "format {n}");
            assert_eq!(&r[l.extra..], &(1..=12).collect::<Vec<u8>>()[..], "format {n}");
        }
    }

    /// The parallel encoder writes the bytes `las-rs` would from its `Point`s.
    #[test]
    fn encoder_writes_the_records_las_rs_would() {
        let mut cloud = utm_cloud(3000);
        cloud.keyframe = Some((0..3000).map(|i| i * 3).collect());
        cloud.scalars.insert("m3c2".into(), (0..3000).map(|i| i as f64 * -0.25).collect());
        for (n, rgb) in [(6, false), (7, true), (3, true), (1, false)] {
            if !rgb {
                cloud.rgb = None;
            }
            let mut format = ::las::point::Format::new(n).unwrap();
            format.extra_bytes = 12;
            let mut builder = Builder::from((1, 4));
            builder.point_format = format;
            let t = Transform { scale: SCALE_M, offset: 452_000.0 };
            builder.transforms = Vector { x: t, y: Transform { scale: SCALE_M, offset: 3_430_000.0 }, z: t };
            let header = builder.into_header().unwrap();
            let dims = vec![
                (
                    ExtraDim { name: "keyframe".into(), data_type: 5, scale: None, offset: None },
                    Column::U32(cloud.keyframe.as_ref().unwrap()),
                ),
                (
                    ExtraDim { name: "m3c2".into(), data_type: 10, scale: None, offset: None },
                    Column::F64(&cloud.scalars["m3c2"]),
                ),
            ];
            let ours = Encoder::new(&header, &cloud, &dims).unwrap().encode(100..3000).unwrap();
            let points = (100..3000).map(|i| {
                let p = cloud.xyz[i];
                let mut extra = cloud.keyframe.as_ref().unwrap()[i].to_le_bytes().to_vec();
                extra.extend_from_slice(&cloud.scalars["m3c2"][i].to_le_bytes());
                Point {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                    intensity: cloud.intensity.as_ref().unwrap()[i],
                    return_number: 1,
                    number_of_returns: 1,
                    gps_time: format.has_gps_time.then(|| cloud.time.as_ref().unwrap()[i]),
                    color: format.has_color.then(|| {
                        let c = cloud.rgb.as_ref().map_or([0, 0, 0], |c| c[i]);
                        Color::new(c[0], c[1], c[2])
                    }),
                    extra_bytes: extra,
                    ..Default::default()
                }
            });
            let theirs = PointDataBuilder::new().for_header(&header).build_from_points(points).unwrap();
            assert!(ours.raw_bytes() == theirs.raw_bytes(), "format {n}");
        }
    }

    #[test]
    fn laz_round_trip_keeps_millimetres_colour_and_attributes() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = utm_cloud(5000);
        c.keyframe = Some((0..5000).map(|i| i as u32 / 10).collect());
        c.set_scalar("m3c2_distance", (0..5000).map(|i| i as f64 * 0.01 - 3.0).collect());
        for ext in ["las", "laz"] {
            let path = dir.path().join(format!("m.{ext}"));
            let opts = LasWriteOptions { point_format: None, crs_wkt: Some("PROJCS[\"test\"]".into()) };
            write_las(&path, &c, &opts).unwrap();
            let back = read_las(&path).unwrap();
            assert_eq!(back.point_format, 7);
            assert_eq!(back.crs_wkt.as_deref(), Some("PROJCS[\"test\"]"));
            for (a, b) in c.xyz.iter().zip(&back.cloud.xyz) {
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() <= 0.0005 + 1e-9, "{a:?} vs {b:?}");
                }
            }
            assert_eq!(back.cloud.rgb, c.rgb);
            assert_eq!(back.cloud.intensity, c.intensity);
            assert_eq!(back.cloud.keyframe, c.keyframe);
            assert_eq!(back.cloud.scalars["m3c2_distance"], c.scalars["m3c2_distance"]);
            let t = back.cloud.time.unwrap();
            assert!((t[4999] - c.time.as_ref().unwrap()[4999]).abs() < 1e-6);
        }
    }

    #[test]
    fn stored_coordinates_are_those_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = utm_cloud(5000);
        let f = dir.path().join("m.laz");
        write_las(&f, &cloud, &LasWriteOptions::default()).unwrap();
        let back = read_las_fields(&f, Fields::XYZ).unwrap().cloud.xyz;
        let stored = stored_xyz(&cloud.xyz).unwrap();
        assert_eq!(stored, back);
        // rounded, not the coordinates as given
        assert_ne!(stored, cloud.xyz);
        assert!(stored_xyz(&[[0.0, 0.0, 0.0], [1e7, 0.0, 0.0]]).is_none());
    }

    #[test]
    fn the_coordinates_alone_read_as_in_a_whole_read() {
        let dir = tempfile::tempdir().unwrap();
        let mut cloud = utm_cloud(120_000);
        cloud.keyframe = Some((0..120_000).map(|i| i / 7).collect());
        for ext in ["las", "laz"] {
            let path = dir.path().join(format!("m.{ext}"));
            write_las(&path, &cloud, &LasWriteOptions::default()).unwrap();
            let all = read_las(&path).unwrap().cloud;
            let xyz = read_las_fields(&path, Fields::XYZ).unwrap().cloud;
            assert!(all.xyz == xyz.xyz, "{ext}");
            assert_eq!(all.keyframe, cloud.keyframe, "{ext}");
            assert!(xyz.rgb.is_none() && xyz.time.is_none() && xyz.keyframe.is_none() && xyz.intensity.is_none());
            let some = read_las_fields(&path, Fields { rgb: true, ..Fields::XYZ }).unwrap().cloud;
            assert_eq!(some.rgb, all.rgb, "{ext}");
            // streamed in batches that end inside a LAZ chunk (50 000 points)
            let mut streamed = Vec::new();
            let mut sizes = Vec::new();
            stream_xyz(&path, 33_333, &mut |b| {
                sizes.push(b.len());
                streamed.extend_from_slice(b);
                Ok(())
            })
            .unwrap();
            assert!(streamed == all.xyz, "{ext}: streamed coordinates");
            assert_eq!(sizes, vec![33_333, 33_333, 33_333, 20_001], "{ext}");
        }
    }

    #[test]
    fn summary_reads_header_only() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.laz");
        write_las(&path, &utm_cloud(100), &LasWriteOptions::default()).unwrap();
        let s = summarize_las(&path).unwrap();
        assert_eq!(s.points, 100);
        assert!(s.compressed);
        assert!((s.bounds.unwrap().min[0] - 452_000.0).abs() < 1e-3);
    }

    #[test]
    fn a_truncated_file_is_refused_with_its_name() {
        let dir = tempfile::tempdir().unwrap();
        for ext in ["las", "laz"] {
            let path = dir.path().join(format!("cut.{ext}"));
            write_las(&path, &utm_cloud(20_000), &LasWriteOptions::default()).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
            let err = read_las(&path).unwrap_err().to_string();
            assert!(err.contains(&format!("cut.{ext}")), "{err}");
        }
    }

    #[test]
    fn a_wrong_extension_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = write_las(&dir.path().join("m.xyz"), &utm_cloud(3), &LasWriteOptions::default()).unwrap_err();
        assert!(err.to_string().contains(".las or .laz"));
    }
}
