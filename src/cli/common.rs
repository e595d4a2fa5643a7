//! Arguments shared by several subcommands.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use spinerig::error::{Error, FieldPath, Problem, Source};
use spinerig::pose::PoseDoc;
use spinerig::{Angles, BendResult, BendSpec, Rig, bend};

/// `--rig R`.
#[derive(Args, Debug, Clone)]
pub struct RigArg {
    /// Built-in rig (adult-average, male-95, female-5) or a rig file's path.
    #[arg(long, value_name = "R", default_value = "adult-average")]
    pub rig: String,
}

impl RigArg {
    /// The rig file, if `--rig` names one (not a built-in), as an input outputs must not replace.
    pub fn input(&self) -> Option<(PathBuf, String)> {
        (!spinerig::rig::BUILTIN_RIGS.contains(&self.rig.as_str())).then(|| (PathBuf::from(&self.rig), format!("the --rig file {}", self.rig)))
    }

    /// Loads the rig.
    pub fn load(&self) -> Result<Rig> {
        Ok(Rig::resolve(&self.rig)?)
    }
}

/// `--stature M` and `--weight KG`: the body the rig is re-sized to.
#[derive(Args, Debug, Clone)]
pub struct BodyArgs {
    /// Stature in metres: spine lengths scale with it, body measurements follow the rig's ANSUR II
    /// regressions (default: the rig's own).
    #[arg(long, value_name = "M")]
    pub stature: Option<f64>,
    /// Body weight in kilograms: breadths, depths and circumferences follow the rig's ANSUR II
    /// regressions on stature and weight (default: the rig's own, or its regression at --stature).
    #[arg(long, value_name = "KG", allow_negative_numbers = true)]
    pub weight: Option<f64>,
}

impl BodyArgs {
    /// The rig re-sized to `--stature` / `--weight` (unchanged when neither is given).
    pub fn apply(&self, rig: Rig) -> Result<Rig> {
        if self.stature.is_none() && self.weight.is_none() {
            return Ok(rig);
        }
        let name = rig.name.clone();
        rig.with_body(self.stature, self.weight, &name).map_err(|e| anyhow::anyhow!("--stature/--weight: {e}"))
    }
}

/// What `bend` and `pose` solve: the rig, the starting pose and the bend parameters.
#[derive(Args, Debug, Clone)]
pub struct SolveArgs {
    #[command(flatten)]
    pub rig: RigArg,
    /// Start from this pose (the JSON `bend --json` prints) instead of the rest pose.
    #[arg(long, value_name = "POSE.json")]
    pub current: Option<PathBuf>,
    #[command(flatten)]
    pub bend: BendSpec,
}

/// Parses `--target F,A,L` (degrees; a negative first value is a value, not a flag). The axial value may
/// be `free` (with `--coupling on`: the axial sum follows the coupling); it is then NaN here and
/// [`SolveArgs::solve_on`] turns it into a free axial sum.
pub fn parse_target(s: &str) -> Result<Angles, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("`{s}` has {} value(s); give three degrees F,A,L such as -52,58,-7", parts.len()));
    }
    let mut v = [0.0; 3];
    for (k, p) in parts.iter().enumerate() {
        if k == 1 && p.eq_ignore_ascii_case("free") {
            v[k] = f64::NAN;
            continue;
        }
        let x: f64 = p.parse().map_err(|_| format!("`{p}` is not a number; give three degrees F,A,L such as -52,58,-7"))?;
        if !x.is_finite() {
            return Err(format!("`{p}` is not a finite number of degrees"));
        }
        v[k] = x;
    }
    Ok(Angles::from_array(v))
}

impl SolveArgs {
    /// The starting pose: `--current` or the rig's rest pose.
    pub fn current(&self, rig: &Rig) -> Result<Vec<Angles>> {
        match &self.current {
            None => Ok(rig.rest_pose()),
            Some(p) => {
                let text = spinerig::io::read_text(p).context("cannot read the --current pose")?;
                Ok(PoseDoc::read_angles(&text, &p.display().to_string(), rig)?)
            }
        }
    }

    /// Loads the rig and bends it to `target`.
    pub fn solve(&self, target: Angles) -> Result<(Rig, BendResult)> {
        self.solve_on(self.rig.load()?, target)
    }

    /// Bends an already loaded (and possibly re-sized) rig to `target`.
    pub fn solve_on(&self, rig: Rig, target: Angles) -> Result<(Rig, BendResult)> {
        let current = self.current(&rig)?;
        let free = target.axial.is_nan();
        let fixed = if free { Angles { axial: 0.0, ..target } } else { target };
        let mut params = self.bend.resolve(&rig, fixed, Source::Arguments, &FieldPath::root())?;
        if free {
            params.ext.free_axial = true;
            params.validate(rig.len(), Source::Arguments)?;
        }
        let result = bend(&rig, &current, &params)?;
        Ok((rig, result))
    }
}

/// How long a clip plays: `--fps`, `--cycles`, `--duration` (shared by `bake` and `trace`).
#[derive(Args, Debug, Clone)]
pub struct TimingArgs {
    /// Frames per second, 1 to 1000 (default: the clip's `fps`, else 30).
    #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = parse_fps)]
    pub fps: Option<u32>,
    /// Repeat each clip's cycle N times (default 1).
    #[arg(long, value_name = "N", conflicts_with = "duration", allow_negative_numbers = true, value_parser = parse_cycles)]
    pub cycles: Option<u32>,
    /// Play this many seconds of each clip, repeating its cycle (a partial last cycle is cut).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub duration: Option<f64>,
}

/// The command line's names for the length settings, for the library's messages.
pub const TIMING_ORIGIN: spinerig::clip::LengthOrigin<'static> =
    spinerig::clip::LengthOrigin { source: "command line", cycles: "--cycles", duration: "--duration", fps: "--fps" };

/// A whole number in `lo..=hi`, read as a signed number first so that `-1` reaches the range check.
fn whole_in(s: &str, lo: i64, hi: i64, unit: &str) -> Result<i64, String> {
    let v: i64 = s.trim().parse().map_err(|_| format!("give a whole number of {unit} from {lo} to {hi}"))?;
    if v < lo || v > hi {
        return Err(format!("{v} is outside {lo}..={hi}; give a whole number of {unit} in that range"));
    }
    Ok(v)
}

/// `--fps N`: 1 to 1000.
pub fn parse_fps(s: &str) -> Result<u32, String> {
    whole_in(s, 1, spinerig::clip::MAX_FPS as i64, "frames per second").map(|v| v as u32)
}

/// `--cycles N`: at least 1.
pub fn parse_cycles(s: &str) -> Result<u32, String> {
    whole_in(s, 1, u32::MAX as i64, "cycles").map(|v| v as u32)
}

impl TimingArgs {
    /// The length: `--duration` if given, else `--cycles` (default 1).
    pub fn length(&self) -> spinerig::clip::Length {
        use spinerig::clip::Length;
        match (self.cycles, self.duration) {
            (_, Some(s)) => Length::Duration(s),
            (Some(c), None) => Length::Cycles(c),
            (None, None) => Length::Cycles(1),
        }
    }
}

/// A clip argument that names a file (not a built-in), as an input outputs must not replace.
pub fn clip_input(spec: &str) -> Option<(PathBuf, String)> {
    spinerig::clip::builtin_text(spec).is_none().then(|| (PathBuf::from(spec), format!("the clip file {spec}")))
}

/// Writes `asset` to every output, all or none: the outputs are checked against the inputs and each
/// other first, every file is staged, then all are put in place together. Prints `wrote FILE (N bytes)`
/// per file unless `quiet`.
pub fn write_outputs(outputs: &[PathBuf], inputs: &[(PathBuf, String)], asset: &spinerig::asset::Asset, quiet: bool) -> Result<()> {
    spinerig::export::check_outputs(outputs, inputs)?;
    let mut staged = Vec::new();
    for p in outputs {
        staged.extend(spinerig::export::stage_file(p, asset)?);
    }
    spinerig::io::commit(staged)?;
    if !quiet {
        // Each output as given, then its side file (a `.gltf`'s `.bin`, when there is binary data).
        for p in outputs {
            for (k, f) in spinerig::export::output_files(p).iter().enumerate() {
                if k == 0 || f.exists() {
                    super::pose::print_written(f)?;
                }
            }
        }
    }
    Ok(())
}

/// This command line's wording of an argument the library names (`fps` → `--fps`, `clip` → `CLIP`).
fn flag(argument: &str) -> String {
    match argument {
        "clip" => "CLIP".into(),
        "output" => "-o".into(),
        other => format!("--{}", other.replace('_', "-")),
    }
}

/// Words a library error about the caller's arguments with this command line's flags
/// (`command line: `--fps` 0 must be between 1 and 1000 …`); other errors pass unchanged.
pub fn word_flags(e: anyhow::Error) -> anyhow::Error {
    match e.downcast::<Error>() {
        Ok(Error::Invalid { input: Source::Arguments, problems }) => {
            let problems = problems
                .into_iter()
                .map(|p| {
                    let rest = p.path.as_str().strip_prefix(p.path.head()).unwrap_or("");
                    Problem { path: FieldPath::from(format!("{}{rest}", flag(p.path.head()))), ..p }
                })
                .collect();
            Error::Invalid { input: Source::File("command line".into()), problems }.into()
        }
        Ok(other) => other.into(),
        Err(e) => e,
    }
}
