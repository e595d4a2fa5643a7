//! Files in and out: reading a rig, clip or manifest as UTF-8 text, and whole-or-nothing output (write
//! to a temporary file beside the destination, then rename).

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// Writes `path` atomically: `fill` writes the content into a buffered temporary file in the same
/// directory, which is flushed and renamed over `path` only if `fill` succeeds. On any error (or if the
/// process dies midway) the temporary file is removed (or left as a hidden `.NAME.*.tmp`) and an existing
/// `path` is left untouched: readers see the old file or the new one, whole. No `fsync`: durability
/// across a power loss is deliberately not paid for (as cargo and rustc do for their outputs).
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> Result<()>,
{
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let io = |action: &'static str| move |error| Error::Io { path: path.into(), action, error };
    let prefix = format!(".{}.", path.file_name().map(|s| s.to_string_lossy()).unwrap_or_default());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // tempfile creates owner-only (0600) files; an output file gets the usual 0666 less the umask.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = builder.tempfile_in(dir).map_err(io("creating a temporary file beside it"))?;
    {
        let mut w = BufWriter::with_capacity(1 << 20, tmp.as_file());
        fill(&mut w)?;
        w.flush().map_err(io("writing"))?;
    }
    tmp.persist(path).map_err(|e| Error::Io { path: path.into(), action: "renaming into place", error: e.error })?;
    Ok(())
}

/// Reads a UTF-8 text file (a rig, clip, manifest or pose); errors name the path and what is wrong:
/// not a regular file (a directory, FIFO or device is refused before it is opened, so nothing blocks),
/// larger than [`Limits::file_bytes`](crate::limits::Limits), a byte-order mark, bytes that are not
/// UTF-8 or a NUL byte (with its offset, line and column).
pub fn read_text(path: &Path) -> Result<String> {
    use std::io::Read;
    let file = path.display().to_string();
    let io = |error| Error::Io { path: path.into(), action: "reading", error };
    let limit = crate::limits::get().file_bytes;
    let too_big = |n: String| {
        Error::invalid(
            &file,
            "(file)",
            format!("is {n} bytes, more than the {limit} bytes an input file may have (limit `file_bytes`); split it or check that it is the right file"),
        )
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a directory" } else { "not a regular file (a FIFO, socket or device)" };
        return Err(Error::invalid(&file, "(file)", format!("is {kind}; give the path of a JSON file")));
    }
    if meta.len() > limit {
        return Err(too_big(meta.len().to_string()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path).and_then(|f| f.take(limit + 1).read_to_end(&mut bytes)).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_big(format!("more than {limit}")));
    }
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        return Err(Error::invalid(&file, "(file)", "starts with a byte-order mark (EF BB BF); save it as UTF-8 without a BOM"));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        Error::invalid(&file, "(file)", format!("is not UTF-8 text (bad byte at offset {offset}); save it as UTF-8 JSON"))
    })?;
    if let Some(offset) = text.find('\0') {
        let line = text[..offset].matches('\n').count() + 1;
        let column = offset - text[..offset].rfind('\n').map_or(0, |i| i + 1) + 1;
        return Err(Error::invalid(
            &file,
            "(file)",
            format!("has a NUL byte at offset {offset} (line {line}, column {column}); JSON text has none, so the file is damaged or not JSON"),
        ));
    }
    Ok(text)
}

/// Maps an `std::io::Error` raised while writing `path` into the library error.
pub fn write_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |error| Error::Io { path: path.into(), action: "writing", error }
}
