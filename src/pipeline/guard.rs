//! Before a command writes anything: the output folder can be one (not a file, not
//! a link to nothing), no product it writes can land on an input, every input
//! `check` would refuse is refused (so a bad second epoch stops the run before the
//! first is processed), and one command at a time writes the folder.

use crate::catalogue::{Catalogue, comparison_folder};
use crate::check;
use std::fs::File;
use std::path::{Component, Path, PathBuf};

/// Why a command refuses to start; nothing has been written.
#[derive(Debug, thiserror::Error)]
pub enum GuardError {
    #[error("--out {}: {detail}", path.display())]
    Output { path: PathBuf, detail: String },
    #[error(
        "{}: the input {} lies in {}, a product folder this command writes into: give another --out",
        catalogue.display(), input.display(), products.display()
    )]
    InputInProducts { catalogue: PathBuf, input: PathBuf, products: PathBuf },
    #[error("{}: {} problem{} (`ascdams check` lists them too):\n  {}", catalogue.display(), problems.len(), if problems.len() == 1 { "" } else { "s" }, problems.join("\n  "))]
    Inputs { catalogue: PathBuf, problems: Vec<String> },
}

/// An exclusive advisory lock (`flock`) on the output folder itself, held while the
/// value lives: no lock file is left behind, and the system drops the lock when
/// the process ends, however it ends.
#[derive(Debug)]
pub struct OutputLock {
    _file: File,
}

/// Where a file written at `p` would land: the path made absolute, component by
/// component, every symbolic link in its existing part resolved (so a `..` after
/// a link goes up from the link's target, as the system does).
pub(crate) fn resolved(p: &Path) -> PathBuf {
    let abs = if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir().unwrap_or_default().join(p) };
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => {
                out.push(other);
                if let Ok(real) = out.canonicalize() {
                    out = real;
                }
            }
        }
    }
    out
}

/// Whether a file written at `a` would land on `b` (symbolic links resolved).
pub fn same_file(a: &Path, b: &Path) -> bool {
    resolved(a) == resolved(b)
}

/// `out` is, or can become, a folder: not a file, not a link to nothing, not
/// below a file.
pub fn check_output_folder(out: &Path) -> Result<(), GuardError> {
    let refuse = |detail: String| Err(GuardError::Output { path: out.to_path_buf(), detail });
    if let Ok(m) = std::fs::symlink_metadata(out) {
        if m.file_type().is_symlink() && !out.exists() {
            let target = std::fs::read_link(out).unwrap_or_default();
            return refuse(format!("a symbolic link to {}, which does not exist", target.display()));
        }
        if out.is_file() {
            return refuse("is a file, not a folder".into());
        }
        return Ok(());
    }
    let mut up = out.parent();
    while let Some(p) = up {
        if p.is_file() {
            return refuse(format!("cannot be made: {} is a file, not a folder", p.display()));
        }
        up = p.parent();
    }
    Ok(())
}

/// Refuses when an input of the catalogue (the catalogue itself included) would be
/// overwritten or removed by a product: when it lies, after resolving symbolic
/// links, in a folder of products under `out` or is the report.
pub fn check_inputs_outside_products(cat: &Catalogue, out: &Path) -> Result<(), GuardError> {
    let mut products: Vec<PathBuf> = vec![out.join(crate::products::REPORT_HTML)];
    for e in &cat.epochs {
        products.push(crate::products::epoch_dir(out, &e.id));
        products.push(out.join("exports").join(&e.id));
    }
    for a in &cat.epochs {
        for b in &cat.epochs {
            if a.id != b.id {
                products.push(out.join("comparisons").join(comparison_folder(&a.id, &b.id)));
            }
        }
    }
    let products: Vec<(PathBuf, PathBuf)> = products.into_iter().map(|p| (resolved(&p), p)).collect();
    let mut inputs: Vec<&Path> = vec![&cat.path];
    for e in &cat.epochs {
        inputs.push(&e.map);
        inputs.extend(e.trajectory.as_deref());
        inputs.extend(e.dom.as_deref());
        inputs.extend(e.barometer.as_deref());
    }
    for input in inputs {
        let r = resolved(input);
        if let Some((_, p)) = products.iter().find(|(real, _)| r.starts_with(real)) {
            return Err(GuardError::InputInProducts {
                catalogue: cat.path.clone(),
                input: input.to_path_buf(),
                products: p.clone(),
            });
        }
    }
    Ok(())
}

/// Takes the output folder's lock (creating the folder), or refuses when another
/// command holds it.
pub fn lock_output(out: &Path) -> Result<OutputLock, GuardError> {
    check_output_folder(out)?;
    let fail = |detail: String| GuardError::Output { path: out.to_path_buf(), detail };
    std::fs::create_dir_all(out).map_err(|e| fail(format!("cannot be made: {e}")))?;
    let file = File::open(out).map_err(|e| fail(format!("cannot be locked: {e}")))?;
    match file.try_lock() {
        Ok(()) => Ok(OutputLock { _file: file }),
        Err(std::fs::TryLockError::WouldBlock) => Err(fail(
            "another ascdams command is writing this folder (it holds the folder's lock): wait for it to finish, or give another --out".into(),
        )),
        Err(std::fs::TryLockError::Error(e)) => Err(fail(format!("cannot be locked: {e}"))),
    }
}

/// Everything a command that processes `epochs` (all when empty) checks before it
/// writes: the output folder, the inputs' places, the inputs themselves (headers,
/// as `check` reads them), and the lock, which the caller holds to its end.
pub fn preflight(cat: &Catalogue, out: &Path, epochs: &[String]) -> Result<OutputLock, GuardError> {
    check_output_folder(out)?;
    check_inputs_outside_products(cat, out)?;
    let report = check::check_headers(cat, epochs);
    if !report.ok() {
        return Err(GuardError::Inputs { catalogue: cat.path.clone(), problems: report.problems });
    }
    lock_output(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolving_takes_links_and_dots_out() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real");
        std::fs::create_dir(&real).unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let want = real.canonicalize().unwrap().join("a/b.csv");
        assert_eq!(resolved(&link.join("a/b.csv")), want);
        assert_eq!(resolved(&link.join("x/../a/./b.csv")), want);
    }

    #[test]
    fn a_second_lock_is_refused_and_a_dropped_one_freed() {
        let dir = tempfile::tempdir().unwrap();
        let first = lock_output(dir.path()).unwrap();
        let e = lock_output(dir.path()).unwrap_err().to_string();
        assert!(e.contains("another ascdams command"), "{e}");
        drop(first);
        lock_output(dir.path()).unwrap();
    }
}
