//! Limits on the work and memory one run may take, checked before the work starts (README, "Limits").
//! The defaults suit every real use; a process may lower or raise them once at start-up with
//! [`set`] (the CLI reads them from the `SPINERIG_LIMITS` environment variable, see [`Limits::parse`]).

use std::sync::RwLock;

/// The limits (see the README's "Limits" section for what each one protects).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Baked frames per run: every clip of one `bake` (or of one batch job) together, each key a clip
    /// passes counted too (each costs one solve). 16 bytes per joint and frame are held.
    pub frames: usize,
    /// Traced points per run: sites × frames (24 bytes each are held).
    pub trace_points: usize,
    /// Bytes of one input file (rig, clip, manifest, pose).
    pub file_bytes: u64,
    /// Bytes of one glTF character file (`bind`, `--onto`, `--skeleton FILE`) and of each file it refers to.
    pub model_bytes: u64,
    /// Jobs of one batch manifest (counted before they are expanded).
    pub jobs: usize,
    /// Joints of one rig (a rig's vertebra labels, top to bottom, allow at most 30).
    pub joints: usize,
}

impl Limits {
    /// The built-in limits.
    pub const DEFAULT: Limits = Limits { frames: 1_000_000, trace_points: 4_000_000, file_bytes: 16 << 20, model_bytes: 512 << 20, jobs: 100_000, joints: 30 };

    /// Parses `name=value,name=value` (names as the fields: `frames`, `trace_points`, `file_bytes`,
    /// `model_bytes`, `jobs`, `joints`; values positive whole numbers) over the defaults. Errors name the bad part.
    pub fn parse(s: &str) -> Result<Limits, String> {
        let mut l = Limits::DEFAULT;
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = part.split_once('=').ok_or_else(|| format!("`{part}` is not name=value"))?;
            let n: u64 = v.trim().parse().ok().filter(|&n| n > 0).ok_or_else(|| format!("`{v}` in `{part}` is not a positive whole number"))?;
            let u = usize::try_from(n).unwrap_or(usize::MAX);
            match k.trim() {
                "frames" => l.frames = u,
                "trace_points" => l.trace_points = u,
                "file_bytes" => l.file_bytes = n,
                "model_bytes" => l.model_bytes = n,
                "jobs" => l.jobs = u,
                "joints" => l.joints = u.min(Limits::DEFAULT.joints),
                other => return Err(format!("`{other}` is not a limit (frames, trace_points, file_bytes, model_bytes, jobs, joints)")),
            }
        }
        Ok(l)
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

static LIMITS: RwLock<Limits> = RwLock::new(Limits::DEFAULT);

/// The limits in force.
pub fn get() -> Limits {
    *LIMITS.read().unwrap_or_else(|e| e.into_inner())
}

/// Sets the limits for the rest of the process (meant for start-up).
pub fn set(l: Limits) {
    *LIMITS.write().unwrap_or_else(|e| e.into_inner()) = l;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_overrides_and_names_bad_parts() {
        let l = Limits::parse("frames=100, jobs=3").unwrap();
        assert_eq!((l.frames, l.jobs, l.trace_points), (100, 3, Limits::DEFAULT.trace_points));
        assert!(Limits::parse("frame=1").unwrap_err().contains("frame"));
        assert!(Limits::parse("frames=0").unwrap_err().contains("0"));
        assert!(Limits::parse("frames").unwrap_err().contains("name=value"));
    }
}
