//! One writer per format; the format follows the output file's extension.

pub mod gltf;
pub mod usd;

use std::path::Path;

use crate::asset::Asset;
use crate::error::{Error, Kind, Result, Source};

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Binary glTF, one file.
    Glb,
    /// JSON glTF with a `.bin` buffer beside it.
    Gltf,
    /// USD text stage (UsdSkel).
    Usda,
}

impl Format {
    /// The format of an output path, from its extension.
    pub fn of(path: &Path) -> Result<Format> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("glb") => Ok(Format::Glb),
            Some("gltf") => Ok(Format::Gltf),
            Some("usda") => Ok(Format::Usda),
            _ => Err(Error::at(
                Source::Arguments,
                "output",
                Kind::Form,
                format!("`{}` has an extension spinerig cannot write; use .glb, .gltf or .usda", path.display()),
            )),
        }
    }
}

/// Writes `asset` to `path` in the format its extension names, whole or not at all (a `.gltf` and its
/// `.bin` as one pair).
pub fn write_file(path: &Path, asset: &Asset) -> Result<()> {
    crate::io::commit(stage_file(path, asset)?)
}

/// Stages `asset` for `path` (the file, and a `.gltf`'s `.bin`) without putting anything in place;
/// [`crate::io::commit`] of several outputs' staged files writes all of them or none.
pub fn stage_file(path: &Path, asset: &Asset) -> Result<Vec<crate::io::Staged>> {
    Ok(match Format::of(path)? {
        Format::Glb => vec![gltf::stage_glb_file(path, asset)?],
        Format::Gltf => gltf::stage_gltf_file(path, asset)?,
        Format::Usda => vec![usd::stage_usda_file(path, asset)?],
    })
}

/// The files writing `path` creates: `path`, and a `.gltf`'s `.bin` beside it.
pub fn output_files(path: &Path) -> Vec<std::path::PathBuf> {
    match Format::of(path) {
        Ok(Format::Gltf) => vec![path.to_path_buf(), gltf::bin_path(path)],
        _ => vec![path.to_path_buf()],
    }
}

/// Checks, before any work, that no output file (`outputs`, with their side files) is one of the
/// `inputs` or another output: paths are compared after resolving symlinks and `..`, so
/// `bake clip.usda -o clip.usda`, `pose --rig rig.glb -o rig.glb` or `bake moves.bin -o moves.gltf`
/// (whose `.bin` would replace the clip) are refused. `inputs` pairs each path with what it is.
pub fn check_outputs(outputs: &[std::path::PathBuf], inputs: &[(std::path::PathBuf, String)]) -> Result<()> {
    let key = |p: &Path| -> std::path::PathBuf {
        if let Ok(c) = std::fs::canonicalize(p) {
            return c;
        }
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        match (std::fs::canonicalize(parent), p.file_name()) {
            (Ok(d), Some(n)) => d.join(n),
            _ => p.to_path_buf(),
        }
    };
    let ins: Vec<(std::path::PathBuf, &str)> = inputs.iter().map(|(p, what)| (key(p), what.as_str())).collect();
    let mut seen: Vec<(std::path::PathBuf, std::path::PathBuf)> = Vec::new();
    for o in outputs {
        for f in output_files(o) {
            let k = key(&f);
            let side = if &f == o { String::new() } else { format!(" (the .bin of {})", o.display()) };
            if let Some((_, what)) = ins.iter().find(|(p, _)| *p == k) {
                return Err(Error::invalid(
                    f.display().to_string(),
                    "-o",
                    format!("is also an input{side}, {what}; writing it would destroy that input, so write the output elsewhere"),
                ));
            }
            if let Some((_, first)) = seen.iter().find(|(p, _)| *p == k) {
                return Err(Error::invalid(
                    f.display().to_string(),
                    "-o",
                    format!("is written twice{side} (also by {}); give every output its own file", first.display()),
                ));
            }
            seen.push((k, o.clone()));
        }
    }
    Ok(())
}
