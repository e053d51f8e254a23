//! Text point clouds: a header line naming `X`, `Y` and `Z` in any case, quoted or
//! not (CloudCompare's `//X` too), the columns separated by commas, semicolons or
//! whitespace, further columns ignored: what PDAL's `readers.text` and
//! CloudCompare's ASCII export write.

use super::{IoError, Result};
use std::path::Path;

const FMT: &str = "text cloud";

fn cleaned(f: &str) -> &str {
    f.trim().trim_matches(|c| c == '"' || c == '\'')
}

fn fields(line: &str, comma: bool) -> Vec<&str> {
    if comma { line.split([',', ';']).map(cleaned).collect() } else { line.split_whitespace().map(cleaned).collect() }
}

/// Reads the `X,Y,Z` of a text cloud.
pub fn read_xyz(path: &Path) -> Result<Vec<[f64; 3]>> {
    let text = std::fs::read(path).map_err(|e| IoError::os(path, e))?;
    let text = std::str::from_utf8(&text).map_err(|_| IoError::format(path, FMT, "not UTF-8 text"))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, head)) = lines.next() else {
        return Err(IoError::format(path, FMT, "the file is empty"));
    };
    let comma = head.contains(',') || head.contains(';');
    let names: Vec<String> =
        fields(head, comma).iter().map(|f| f.trim_start_matches("//").trim().to_ascii_lowercase()).collect();
    let col = |want: &str| names.iter().position(|n| n == want);
    let (Some(ix), Some(iy), Some(iz)) = (col("x"), col("y"), col("z")) else {
        return Err(IoError::format(
            path,
            FMT,
            "the first line is no header naming X, Y and Z (as PDAL's readers.text and CloudCompare's ASCII export write)",
        ));
    };
    let mut out = Vec::new();
    for (k, line) in lines {
        let f = fields(line, comma);
        let value = |i: usize, name: &str| -> Result<f64> {
            let v =
                f.get(i).ok_or_else(|| IoError::line(path, k as u64 + 1, format!("no {name} (column {})", i + 1)))?;
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => {
                    Err(IoError::line(path, k as u64 + 1, format!("{name} (column {}) is not a finite number", i + 1)))
                }
            }
        };
        out.push([value(ix, "X")?, value(iy, "Y")?, value(iz, "Z")?]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_as_pdal_and_cloudcompare_write_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.txt");
        for text in [
            "X,Y,Z,Intensity\n1,2,3,9\n4.5,5,6,9\n",
            "\"X\",\"Y\",\"Z\"\n1,2,3\n4.5,5,6\n",
            "//X,Y,Z,R,G,B\n1,2,3,0,0,0\n4.5,5,6,0,0,0\n",
            "intensity x y z\n9 1 2 3\n9 4.5 5 6\n",
        ] {
            std::fs::write(&p, text).unwrap();
            assert_eq!(read_xyz(&p).unwrap(), vec![[1.0, 2.0, 3.0], [4.5, 5.0, 6.0]], "{text}");
        }
        for (text, says) in [("1,2,3\n", "no header"), ("x,y,z\n1,2\n", "line 2"), ("x y z\n1 a 3\n", "Y (column 2)")] {
            std::fs::write(&p, text).unwrap();
            let e = read_xyz(&p).unwrap_err().to_string();
            assert!(e.contains("c.txt") && e.contains(says), "{e}");
        }
    }
}
