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

/// Writes `asset` to `path` in the format its extension names, whole or not at all.
pub fn write_file(path: &Path, asset: &Asset) -> Result<()> {
    match Format::of(path)? {
        Format::Glb => gltf::write_glb_file(path, asset),
        Format::Gltf => gltf::write_gltf_file(path, asset),
        Format::Usda => usd::write_usda_file(path, asset),
    }
}
