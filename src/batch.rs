//! Batch generation: a manifest of rigs, statures, weights, clips and formats expands into jobs, one asset
//! each, run in parallel (rayon). A bad entry fails alone; identical inputs give byte-identical files.
//! The manifest format, names and shards: docs/design/batch.md.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Deserialize;

use crate::asset::{Asset, Body, BodyKind};
use crate::clip::{self, Clip, Length};
use crate::error::{Error, Result};
use crate::rig::Rig;
use crate::torso::SkinMode;

/// Values of one matrix axis (statures in metres, weights in kilograms): a list, or an evenly spaced
/// inclusive range.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Statures {
    /// Explicit values.
    List(Vec<f64>),
    /// `count` values evenly spaced from `from` to `to` (inclusive).
    Range {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// How many.
        count: usize,
    },
}

/// Body weights of the matrix, kilograms (same shapes as [`Statures`]).
pub type Weights = Statures;

impl Statures {
    /// The values, checked: `what` names the field in errors, each value must lie in `lo..hi` `unit`.
    fn values(&self, file: &str, what: &str, lo: f64, hi: f64, unit: &str) -> Result<Vec<f64>> {
        let v: Vec<f64> = match self {
            Statures::List(v) => v.clone(),
            Statures::Range { from, to, count } => {
                if *count == 0 || *count > 1_000_000 {
                    return Err(Error::invalid(file, format!("{what}.count"), format!("{count} must be between 1 and 1000000")));
                }
                (0..*count).map(|i| if *count == 1 { *from } else { from + (to - from) * i as f64 / (*count - 1) as f64 }).collect()
            }
        };
        for (i, s) in v.iter().enumerate() {
            if !(s.is_finite() && *s > lo && *s < hi) {
                let noun = what.trim_end_matches('s');
                return Err(Error::invalid(file, format!("{what}[{i}]"), format!("{s} is not a human {noun} ({lo} to {hi} {unit})")));
            }
        }
        Ok(v)
    }
}

/// One explicit job.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Output file stem.
    pub name: String,
    /// Built-in rig name or rig file path (default `adult-average`).
    #[serde(default)]
    pub rig: Option<String>,
    /// Stature to scale the rig to, metres (default: the rig's own).
    #[serde(default)]
    pub stature: Option<f64>,
    /// Body weight, kilograms (default: the rig's regression at the stature).
    #[serde(default)]
    pub weight: Option<f64>,
    /// Clips baked into this asset (built-in names or clip files); empty = rest pose only.
    #[serde(default)]
    pub clips: Vec<String>,
    /// `glb`, `gltf` or `usda` (default: the manifest's first format).
    #[serde(default)]
    pub format: Option<String>,
}

/// A batch manifest (see the module documentation).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Rigs of the matrix.
    #[serde(default)]
    pub rigs: Vec<String>,
    /// Statures of the matrix (metres).
    #[serde(default)]
    pub statures: Option<Statures>,
    /// Body weights of the matrix (kilograms).
    #[serde(default)]
    pub weights: Option<Weights>,
    /// Clips of the matrix (one asset per clip).
    #[serde(default)]
    pub clips: Vec<String>,
    /// Formats (`glb`, `gltf`, `usda`); default `["glb"]`.
    #[serde(default)]
    pub formats: Vec<String>,
    /// Keys per second (default 30).
    #[serde(default)]
    pub fps: Option<u32>,
    /// Cycles per clip (default 1); exclusive with `duration`.
    #[serde(default)]
    pub cycles: Option<u32>,
    /// Seconds per clip, repeating the cycle; exclusive with `cycles`.
    #[serde(default)]
    pub duration: Option<f64>,
    /// `smooth` (default) or `slices`.
    #[serde(default)]
    pub skin: Option<String>,
    /// `on` or `off` (default): lateral/axial coupling in every clip move (as `bake --coupling`).
    #[serde(default)]
    pub coupling: Option<String>,
    /// `on` or `off` (default): posture-dependent limits in every clip move (as `bake --coupled-limits`).
    #[serde(default)]
    pub coupled_limits: Option<String>,
    /// `figure` (default: the whole body) or `torso` (the figure's torso, cut and capped).
    #[serde(default)]
    pub body: Option<String>,
    /// Metres between anchor statures (0.001 to 0.1; smooth skin only; default: none, every body built
    /// at its own stature): bodies are built at the rig's own stature plus whole multiples of this, and
    /// a stature between two is blended from their bodies ([`Body::between`]); see [`Settings::anchors`].
    #[serde(default)]
    pub anchor_spacing: Option<f64>,
    /// Explicit jobs.
    #[serde(default)]
    pub entries: Vec<Entry>,
}

/// One expanded job.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Where the job came from (`rigs[0] × statures[3] × clips[0] × formats[0]`, or `entries[2]`).
    pub origin: String,
    /// Output file name (in the output directory).
    pub file: String,
    /// Rig name or path.
    pub rig: String,
    /// Stature to scale to, metres.
    pub stature: Option<f64>,
    /// Body weight, kilograms.
    pub weight: Option<f64>,
    /// Clip names or paths.
    pub clips: Vec<String>,
}

/// Settings shared by all jobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Keys per second.
    pub fps: u32,
    /// How long each clip runs.
    pub length: Length,
    /// Skinning mode.
    pub skin: SkinMode,
    /// Coupling and posture-dependent limits set for every clip move (unset: each move's own).
    pub extensions: crate::bend::ExtensionSpec,
    /// Which body the assets carry.
    pub body: BodyKind,
    /// Metres between anchor statures, or `None` to build every body at its own stature. With a
    /// spacing `h`, a job at stature `s` between the anchors `s₀ + k·h` and `s₀ + (k + 1)·h` (`s₀` the
    /// rig's own stature, the weight the job's) gets the body blended between theirs, each anchor built
    /// once for all its jobs: far cheaper when many statures share a rig, and close (at 2 cm, 0.02 mm on
    /// average in the mesh and 0.7 mm at most, see BENCHMARKS.md) to the body built at `s` itself, which a job on an anchor gets.
    pub anchors: Option<f64>,
}

/// A 1-based shard `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// Parses `K/N` with `1 <= K <= N`.
    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("`{s}` is not K/N (e.g. 3/8)"))?;
        let k: usize = k.trim().parse().map_err(|_| format!("`{k}` in `{s}` is not a shard number"))?;
        let n: usize = n.trim().parse().map_err(|_| format!("`{n}` in `{s}` is not a shard count"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("`{s}` needs 1 <= K <= N"));
        }
        Ok(Shard { index: k, count: n })
    }
}

/// Outcome of one job.
#[derive(Debug)]
pub struct JobResult {
    /// The job.
    pub job: Job,
    /// Bytes written, or why it failed.
    pub outcome: Result<u64>,
}

/// A stature in millimetres as the shortest text at 0.01 mm resolution (`1.7` → `1700`, `1.4505` → `1450.5`).
fn millimetres(s: f64) -> String {
    format!("{}", (s * 100_000.0).round() / 100.0)
}

/// The name part of a rig or clip given as a built-in name or a path: the file stem of its last
/// component, made portable (see [`portable`]), so a job's file always lands inside the output directory.
fn stem(spec: &str) -> String {
    let p = Path::new(spec);
    let s = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "unnamed".into());
    s.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect()
}

/// Longest output file name, bytes.
const MAX_NAME: usize = 200;

/// Why `name` is not a portable file name (letters, digits, `.`, `_`, `-`; not starting with `.` or `-`;
/// at most 200 bytes; not a name Windows reserves), or `None` when it is one.
fn not_portable(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("is empty".into());
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || "._-".contains(*c))) {
        return Some(format!("contains {}, which is not portable in a file name (use letters, digits, `.`, `_`, `-`)", crate::show::quoted(&c.to_string())));
    }
    if name.starts_with(['.', '-']) {
        return Some("starts with `.` or `-`".into());
    }
    if name.len() > MAX_NAME {
        return Some(format!("is {} bytes long, more than the {MAX_NAME} a file name may have here", name.len()));
    }
    let base = name.split('.').next().unwrap_or("").to_ascii_uppercase();
    let reserved = matches!(base.as_str(), "CON" | "PRN" | "AUX" | "NUL")
        || (base.len() == 4 && (base.starts_with("COM") || base.starts_with("LPT")) && base.as_bytes()[3].is_ascii_digit());
    reserved.then(|| format!("is `{base}`, a device name on Windows"))
}

/// A value as the shortest text at 0.01 resolution (`80` → `80`, `72.456` → `72.46`).
fn hundredths(w: f64) -> String {
    format!("{}", (w * 100.0).round() / 100.0)
}

impl Manifest {
    /// Reads and checks a manifest file.
    pub fn load(path: &Path) -> Result<Manifest> {
        let file = path.display().to_string();
        let m: Manifest = crate::error::from_json(&crate::io::read_text(path)?, &file)?;
        m.settings(&file)?;
        m.jobs(&file)?;
        Ok(m)
    }

    /// The shared settings, checked.
    pub fn settings(&self, file: &str) -> Result<Settings> {
        let fps = self.fps.unwrap_or(clip::DEFAULT_FPS);
        if fps == 0 || fps > clip::MAX_FPS {
            return Err(Error::invalid(file, "fps", format!("{fps} must be between 1 and {}", clip::MAX_FPS)));
        }
        let length = match (self.cycles, self.duration) {
            (Some(_), Some(_)) => return Err(Error::invalid(file, "duration", "and `cycles` are both given; keep one")),
            (Some(0), None) => return Err(Error::invalid(file, "cycles", "0 must be at least 1")),
            (Some(c), None) => Length::Cycles(c),
            (None, Some(d)) if !(d.is_finite() && d > 0.0) => {
                return Err(Error::invalid(file, "duration", format!("{} must be a positive number of seconds", crate::show::short(d))));
            }
            (None, Some(d)) => Length::Duration(d),
            (None, None) => Length::Cycles(1),
        };
        let skin = match self.skin.as_deref() {
            None | Some("smooth") => SkinMode::Smooth,
            Some("slices") => SkinMode::Slices,
            Some(other) => return Err(Error::invalid(file, "skin", format!("`{other}` is not `smooth` or `slices`"))),
        };
        let switch = |field: &str, v: &Option<String>| -> Result<Option<bool>> {
            v.as_deref().map(|t| crate::bend::parse_yes_no(t).map_err(|_| Error::invalid(file, field, format!("`{t}` is not `on` or `off`")))).transpose()
        };
        let extensions =
            crate::bend::ExtensionSpec { coupling: switch("coupling", &self.coupling)?, coupled_limits: switch("coupled_limits", &self.coupled_limits)? };
        let body = match self.body.as_deref() {
            None | Some("figure") => BodyKind::Figure,
            Some("torso") => BodyKind::TorsoCut,
            Some(other) => return Err(Error::invalid(file, "body", format!("`{other}` is not `figure` or `torso`"))),
        };
        let anchors = match self.anchor_spacing {
            None => None,
            Some(h) if !(h.is_finite() && (0.001..=0.1).contains(&h)) => {
                return Err(Error::invalid(file, "anchor_spacing", format!("{} m must be between 0.001 and 0.1", crate::show::short(h))));
            }
            Some(_) if skin == SkinMode::Slices => {
                return Err(Error::invalid(
                    file,
                    "anchor_spacing",
                    "blends smooth skin only (a blend of rigid slices is not rigid); remove it or use \"skin\": \"smooth\"",
                ));
            }
            Some(h) => Some(h),
        };
        Ok(Settings { fps, length, skin, extensions, body, anchors })
    }

    /// Expands the matrix and the entries into jobs, in a fixed order; checks names, formats,
    /// weights and statures (rigs and clips are checked when each job runs, so one bad one fails alone).
    pub fn jobs(&self, file: &str) -> Result<Vec<Job>> {
        let formats: Vec<String> = if self.formats.is_empty() { vec!["glb".into()] } else { self.formats.clone() };
        for (i, f) in formats.iter().enumerate() {
            if !matches!(f.as_str(), "glb" | "gltf" | "usda") {
                return Err(Error::invalid(file, format!("formats[{i}]"), format!("`{f}` is not glb, gltf or usda")));
            }
        }
        self.check_job_count(file, formats.len())?;
        let mut jobs = self.matrix_jobs(file, &formats)?;
        jobs.extend(self.entry_jobs(file, &formats[0])?);
        if jobs.is_empty() {
            return Err(Error::invalid(file, "entries", "the manifest lists no jobs; give rigs and clips, or entries"));
        }
        let mut names = BTreeSet::new();
        for j in &jobs {
            if let Some(why) = not_portable(&j.file) {
                return Err(Error::invalid(file, j.origin.clone(), format!("would write {}, which {why}", crate::show::quoted(&j.file))));
            }
            if !names.insert(j.file.to_ascii_lowercase()) {
                return Err(Error::invalid(file, j.origin.clone(), format!("writes `{}`, which another job writes too; give distinct names", j.file)));
            }
        }
        Ok(jobs)
    }

    /// Counts the jobs before expanding them (a manifest of 1000 rigs × 10⁶ statures fails here, nothing
    /// allocated) against the `jobs` limit.
    fn check_job_count(&self, file: &str, formats: usize) -> Result<()> {
        let axis_len = |what: &str, axis: &Option<Statures>| match axis {
            None => Ok(1),
            Some(Statures::List(v)) => Ok(v.len()),
            Some(Statures::Range { count, .. }) if *count == 0 || *count > 1_000_000 => {
                Err(Error::invalid(file, format!("{what}.count"), format!("{count} must be between 1 and 1000000")))
            }
            Some(Statures::Range { count, .. }) => Ok(*count),
        };
        let n_statures = axis_len("statures", &self.statures)?;
        let n_weights = axis_len("weights", &self.weights)?;
        let matrix = [self.rigs.len(), n_statures, n_weights, self.clips.len(), formats].iter().fold(1u128, |a, &b| a * b as u128);
        let max = crate::limits::get().jobs;
        let total = matrix + self.entries.len() as u128;
        if total > max as u128 {
            return Err(Error::invalid(
                file,
                "rigs",
                format!(
                    "{} rigs × {n_statures} statures × {n_weights} weights × {} clips × {formats} formats + {} entries = {} jobs, more than the {max} one manifest may hold (limit `jobs`); split the manifest",
                    self.rigs.len(),
                    self.clips.len(),
                    self.entries.len(),
                    crate::show::count(total as f64)
                ),
            ));
        }
        Ok(())
    }

    /// The jobs of the matrix rigs × statures × weights × clips × formats, in that nesting order.
    fn matrix_jobs(&self, file: &str, formats: &[String]) -> Result<Vec<Job>> {
        let statures: Vec<Option<f64>> = match &self.statures {
            None => vec![None],
            Some(v) => v.values(file, "statures", 0.5, 3.0, "metres")?.into_iter().map(Some).collect(),
        };
        let weights: Vec<Option<f64>> = match &self.weights {
            None => vec![None],
            Some(v) => v.values(file, "weights", 1.0, 500.0, "kilograms")?.into_iter().map(Some).collect(),
        };
        if self.rigs.is_empty() && !self.clips.is_empty() && self.entries.is_empty() {
            return Err(Error::invalid(file, "rigs", "is empty; list at least one rig (e.g. \"adult-average\")"));
        }
        if !self.rigs.is_empty() && self.clips.is_empty() {
            return Err(Error::invalid(file, "clips", "is empty; list at least one clip (e.g. \"breathing\")"));
        }
        let mut jobs = Vec::new();
        for (ri, rig) in self.rigs.iter().enumerate() {
            for (si, st) in statures.iter().enumerate() {
                for (wi, wt) in weights.iter().enumerate() {
                    for (ci, clip) in self.clips.iter().enumerate() {
                        for (fi, fmt) in formats.iter().enumerate() {
                            let size = st.map(|s| format!("-s{}", millimetres(s))).unwrap_or_default();
                            let mass = wt.map(|w| format!("-w{}", hundredths(w))).unwrap_or_default();
                            let w_axis = if self.weights.is_some() { format!(" × weights[{wi}]") } else { String::new() };
                            jobs.push(Job {
                                origin: format!("rigs[{ri}] × statures[{si}]{w_axis} × clips[{ci}] × formats[{fi}]"),
                                file: format!("{}{size}{mass}-{}.{fmt}", stem(rig), stem(clip)),
                                rig: rig.clone(),
                                stature: *st,
                                weight: *wt,
                                clips: vec![clip.clone()],
                            });
                        }
                    }
                }
            }
        }
        Ok(jobs)
    }

    /// The explicit entries, each one job (`default_format` when an entry names none).
    fn entry_jobs(&self, file: &str, default_format: &str) -> Result<Vec<Job>> {
        let mut jobs = Vec::new();
        for (i, e) in self.entries.iter().enumerate() {
            let at = |f: &str| format!("entries[{i}].{f}");
            if let Some(why) = not_portable(&e.name) {
                return Err(Error::invalid(file, at("name"), format!("{} {why}; give a plain file stem", crate::show::quoted(&e.name))));
            }
            let mut seen = BTreeSet::new();
            for (k, c) in e.clips.iter().enumerate() {
                if !seen.insert(stem(c).to_ascii_lowercase()) {
                    return Err(Error::invalid(
                        file,
                        at(&format!("clips[{k}]")),
                        format!("{} is given twice; every animation in a file needs its own name", crate::show::quoted(c)),
                    ));
                }
            }
            let fmt = e.format.clone().unwrap_or_else(|| default_format.to_string());
            if !matches!(fmt.as_str(), "glb" | "gltf" | "usda") {
                return Err(Error::invalid(file, at("format"), format!("`{fmt}` is not glb, gltf or usda")));
            }
            jobs.push(Job {
                origin: format!("entries[{i}]"),
                file: format!("{}.{fmt}", e.name),
                rig: e.rig.clone().unwrap_or_else(|| "adult-average".into()),
                stature: e.stature,
                weight: e.weight,
                clips: e.clips.clone(),
            });
        }
        Ok(jobs)
    }
}

/// Keeps the jobs of one shard (see the module documentation).
pub fn shard(jobs: Vec<Job>, shard: Option<Shard>) -> Vec<Job> {
    match shard {
        None => jobs,
        Some(s) => jobs.into_iter().enumerate().filter(|(i, _)| i % s.count == s.index - 1).map(|(_, j)| j).collect(),
    }
}

/// Builds and writes one job's asset into `dir`, returning the bytes written.
pub fn run_job(job: &Job, settings: &Settings, dir: &Path) -> Result<u64> {
    run_job_on(job, settings, dir, &mut None)
}

/// [`run_job`] on a body shared with the jobs before it: `body` is the body of the job's rig (built
/// here when `None`, then kept for the next job of the same rig, stature and weight).
fn run_job_on(job: &Job, settings: &Settings, dir: &Path, body: &mut Option<Body>) -> Result<u64> {
    let mut rig = Rig::resolve(&job.rig)?;
    if job.stature.is_some() || job.weight.is_some() {
        let size = job.stature.map(|s| format!("-s{}", millimetres(s))).unwrap_or_default();
        let mass = job.weight.map(|w| format!("-w{}", hundredths(w))).unwrap_or_default();
        let name = format!("{}{size}{mass}", rig.name);
        rig = rig.with_body(job.stature, job.weight, &name)?;
    }
    // Every clip resolved and its run checked (names unique, frames within the limit) before any work.
    let origin = clip::LengthOrigin { source: "manifest", cycles: "cycles", duration: "duration", fps: "fps" };
    let mut plans = Vec::with_capacity(job.clips.len());
    let mut sizes = Vec::with_capacity(job.clips.len());
    for c in &job.clips {
        let label = clip::source_label(c);
        let mut plan = Clip::resolve(c)?.plan(&rig, &label)?;
        plan.set_extensions(&settings.extensions);
        if plans.iter().any(|p: &clip::Plan| p.name == plan.name) {
            return Err(Error::invalid(
                label,
                "name",
                format!("{} is the name of another clip of this job; every animation in a file needs its own name", crate::show::quoted(&plan.name)),
            ));
        }
        sizes.push(clip::check_run(&plan, settings.fps, settings.length, &origin)?);
        plans.push(plan);
    }
    clip::check_total(&sizes, &job.origin)?;
    let rest = rig.rest_pose();
    let body = match body {
        Some(b) => b,
        None => body.insert(Body::build(&rig, settings.skin, settings.body)?),
    };
    let mut asset = Asset::from_body(rig, &rest, body)?;
    for plan in &plans {
        asset.animations.push(clip::bake_plan(&asset.rig, plan, settings.fps, settings.length, &mut |_, _| {})?);
    }
    let path: PathBuf = dir.join(&job.file);
    let mut inputs: Vec<(PathBuf, String)> = Vec::new();
    if !crate::rig::BUILTIN_RIGS.contains(&job.rig.as_str()) {
        inputs.push((PathBuf::from(&job.rig), format!("the rig file {}", job.rig)));
    }
    for c in job.clips.iter().filter(|c| clip::builtin_text(c).is_none()) {
        inputs.push((PathBuf::from(c), format!("the clip file {c}")));
    }
    crate::export::check_outputs(std::slice::from_ref(&path), &inputs)?;
    crate::export::write_file(&path, &asset)?;
    let mut bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    if path.extension().is_some_and(|e| e == "gltf") {
        bytes += std::fs::metadata(crate::export::gltf::bin_path(&path)).map(|m| m.len()).unwrap_or(0);
    }
    Ok(bytes)
}

/// Runs every job in parallel over the cores, calling `done` after each (from any thread); returns the
/// results in job order. One failing job never stops the others. Jobs of the same rig, stature and
/// weight run one after the other on one body, built once (the settings' skin and body kind are
/// every job's); with [`Settings::anchors`], that body is blended from the two anchors round its
/// stature, built a few at a time in stature order, each once, and dropped after its last job.
pub fn run_all(jobs: &[Job], settings: &Settings, dir: &Path, done: &(dyn Fn(&JobResult) + Sync)) -> Vec<JobResult> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut of_key: HashMap<(&str, Option<u64>, Option<u64>), usize> = HashMap::new();
    for (i, job) in jobs.iter().enumerate() {
        let key = (job.rig.as_str(), job.stature.map(f64::to_bits), job.weight.map(f64::to_bits));
        let g = *of_key.entry(key).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(i);
    }
    let plans: Vec<Option<Between>> = groups.iter().map(|g| settings.anchors.and_then(|h| Between::of(&jobs[g[0]], h))).collect();
    let run = |g: usize, mut body: Option<Body>| {
        groups[g]
            .iter()
            .map(|&i| {
                let outcome = run_job_on(&jobs[i], settings, dir, &mut body);
                let r = JobResult { job: jobs[i].clone(), outcome };
                done(&r);
                (i, r)
            })
            .collect::<Vec<_>>()
    };
    let (mut pending, exact): (Vec<usize>, Vec<usize>) = (0..groups.len()).partition(|&g| plans[g].is_some());
    let mut results: Vec<(usize, JobResult)> = exact.par_iter().flat_map_iter(|&g| run(g, None)).collect();
    // The anchors in (rig, weight, stature) order: each chunk's bodies serve the jobs between them and
    // the anchors before; an anchor is dropped once every job between it and its neighbours is done.
    let mut users: HashMap<AnchorKey, usize> = HashMap::new();
    for key in plans.iter().flatten().flat_map(Between::keys) {
        *users.entry(key).or_default() += 1;
    }
    let mut keys: Vec<AnchorKey> = users.keys().cloned().collect();
    keys.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)).then(f64::from_bits(a.2).total_cmp(&f64::from_bits(b.2))));
    let mut built: HashMap<AnchorKey, Option<Body>> = HashMap::new();
    for chunk in keys.chunks(ANCHOR_CHUNK) {
        built.extend(chunk.par_iter().map(|key| (key.clone(), anchor_body(key, settings))).collect::<Vec<_>>());
        let (ready, rest): (Vec<usize>, Vec<usize>) =
            pending.iter().partition(|&&g| plans[g].as_ref().is_some_and(|p| p.keys().iter().all(|k| built.contains_key(k))));
        results.par_extend(ready.par_iter().flat_map_iter(|&g| {
            let p = plans[g].as_ref().expect("planned");
            let [a, b] = p.keys().map(|k| built[&k].as_ref());
            // Without both anchors, or when they do not blend (the shoulder girdle rides on another
            // vertebra in each), the job builds its own body (and reports any error of its own).
            run(g, a.zip(b).and_then(|(a, b)| Body::between(a, b, p.t).ok()))
        }));
        for key in ready.iter().flat_map(|&g| plans[g].as_ref().expect("planned").keys()) {
            let left = users.get_mut(&key).expect("counted");
            *left -= 1;
            if *left == 0 {
                built.remove(&key);
            }
        }
        pending = rest;
    }
    results.sort_by_key(|r| r.0);
    results.into_iter().map(|r| r.1).collect()
}

/// How many anchor bodies a batch builds at a time (in parallel), besides those still needed.
const ANCHOR_CHUNK: usize = 8;

/// Which anchor bodies a body is blended from: the rig, the job's weight, the anchors' statures
/// (metres) and how far along from the lower one (0 to 1, exclusive).
#[derive(Clone, Debug, PartialEq)]
struct Between {
    rig: String,
    weight: Option<f64>,
    statures: [f64; 2],
    t: f64,
}

/// An anchor body's key: the rig, its weight's and its stature's bits.
type AnchorKey = (String, Option<u64>, u64);

impl Between {
    /// The anchors of `job`'s body at spacing `h` (metres), or `None` when the job gives no stature,
    /// its rig does not resolve (the job reports why) or its stature is an anchor's (within 1 µm).
    fn of(job: &Job, h: f64) -> Option<Between> {
        let s = job.stature?;
        let own = Rig::resolve(&job.rig).ok()?.anthropometry.stature;
        let k = ((s - own) / h).floor();
        let lo = own + k * h;
        let t = (s - lo) / h;
        if t * h < 1e-6 || (1.0 - t) * h < 1e-6 {
            return None;
        }
        Some(Between { rig: job.rig.clone(), weight: job.weight, statures: [lo, own + (k + 1.0) * h], t })
    }

    fn keys(&self) -> [AnchorKey; 2] {
        self.statures.map(|s| (self.rig.clone(), self.weight.map(f64::to_bits), s.to_bits()))
    }
}

/// The body of an anchor, or `None` when it cannot be built (e.g. its stature and weight leave the
/// rig's data).
fn anchor_body(key: &AnchorKey, settings: &Settings) -> Option<Body> {
    let rig = Rig::resolve(&key.0).ok()?.with_body(Some(f64::from_bits(key.2)), key.1.map(f64::from_bits), &key.0).ok()?;
    Body::build(&rig, settings.skin, settings.body).ok()
}
