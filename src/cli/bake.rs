//! `spinerig bake CLIP... -o FILE...`: bake clips (built-in names or clip files) into one animated
//! asset, one animation per clip, every joint keyed at every frame.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use spinerig::asset::Asset;
use spinerig::clip::{self, Clip};
use spinerig::export::Format;

use super::common::{BodyArgs, RigArg, TIMING_ORIGIN, TimingArgs, clip_input, write_outputs};
use super::pose::{BodyArg, SkinArg};

/// Arguments of `spinerig bake`.
#[derive(Args, Debug)]
pub struct BakeCli {
    /// Clips to bake: built-in names (breathing, roll, circle) or clip files (JSON); one animation each.
    #[arg(required = true, value_name = "CLIP")]
    pub clips: Vec<String>,
    #[command(flatten)]
    pub timing: TimingArgs,
    #[command(flatten)]
    pub rig: RigArg,
    #[command(flatten)]
    pub body: BodyArgs,
    #[command(flatten)]
    pub ext: spinerig::bend::ExtensionSpec,
    /// How the torso slices are skinned.
    #[arg(long, value_enum, value_name = "slices|smooth", default_value = "smooth")]
    pub skin: SkinArg,
    /// Which body carries the spine: the whole figure or a torso only.
    #[arg(long = "body", value_enum, value_name = "figure|torso", default_value = "figure")]
    pub figure: BodyArg,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Output file (.glb, .gltf with a .bin beside it, or .usda); may be given more than once.
    #[arg(short = 'o', long = "output", value_name = "FILE", required = true)]
    pub output: Vec<PathBuf>,
    #[command(flatten)]
    pub target: SkeletonArgs,
    /// Play the clips on a character bound with `spinerig bind` instead of the built-in torso: the file
    /// is written back (.glb) with one animation per clip (and its corrective morphs keyed, if it has
    /// them), everything else as it was.
    #[arg(long, value_name = "BOUND.glb", conflicts_with = "skeleton")]
    pub onto: Option<PathBuf>,
    /// With --onto: fit the corrective morphs to the character's mesh if it has none, and key them.
    #[arg(long, value_enum, value_name = "yes|no", default_value = "yes", requires = "onto")]
    pub correctives: super::bind::YesNo,
}

/// `--skeleton` and its options: retarget onto a game skeleton instead of writing the vertebral asset.
#[derive(Args, Debug, Clone)]
pub struct SkeletonArgs {
    /// Retarget the clips onto this skeleton's own spine bones (rotations only): a built-in skeleton
    /// (mixamo, ue5, vrm, unity) or a character file (.glb/.gltf), which is written back with the clips
    /// added. Outputs must be .glb.
    #[arg(long, value_name = "mixamo|ue5|vrm|unity|FILE.glb")]
    pub skeleton: Option<String>,
    /// The file's spine chain, bottom to top: the hips, the spine bones, the neck (or just HIPS,NECK).
    #[arg(long, value_name = "HIPS,SPINE,...,NECK", value_delimiter = ',', requires = "skeleton")]
    pub spine: Option<Vec<String>>,
    /// Vertebral joints per spine bone, bottom to top, summing to the joints below the neck (17 on an
    /// 18-joint rig); default: the preset's, or for a file each spine bone takes the joints nearest it.
    #[arg(long, value_name = "N,N,...", value_delimiter = ',', requires = "skeleton")]
    pub groups: Option<Vec<usize>>,
    /// Write the measured retargeting errors and the per-key reference (group ends, children) as JSON.
    #[arg(long, value_name = "FILE.json", requires = "skeleton")]
    pub report: Option<PathBuf>,
}

pub fn run(c: BakeCli) -> Result<()> {
    let inputs = check_files(&c)?;
    // With --onto, the outputs against the character (a .vrm needs its humanoid map), before baking.
    let onto = c.onto.as_ref().map(|p| spinerig::character::GltfFile::read(p)).transpose()?;
    if let Some(doc) = &onto {
        super::bind::check_character_outputs(&c.output, doc, true)?;
    }
    let rig = c.body.apply(c.rig.load()?)?;
    let len = c.timing.length();
    let plans = plan_clips(&c, &rig, len)?;
    let animations = bake_all(&rig, &plans, len, !c.quiet && std::io::stderr().is_terminal())?;
    if let Some(doc) = onto {
        return write_onto(&c, doc, &rig, animations);
    }
    if let Some(target) = &c.target.skeleton {
        return super::retarget::run(&rig, &animations, target, &c.target, &c.output, c.quiet);
    }
    let pose = rig.rest_pose();
    let mut asset = Asset::with_body(rig, &pose, c.skin.into(), c.figure.into())?;
    asset.animations = animations;
    write_outputs(&c.output, &inputs, &asset, c.quiet)?;
    if !c.quiet {
        for a in &asset.animations {
            println!("  animation {}: {} frames at {} fps ({:.2} s)", a.name, a.frames(), a.fps, a.duration());
        }
    }
    Ok(())
}

/// Checks every output extension and that no output (nor the report) is an input, before any work, so
/// a typo fails fast and writes nothing; returns the inputs (path, how to name it).
fn check_files(c: &BakeCli) -> Result<Vec<(PathBuf, String)>> {
    for p in &c.output {
        if c.onto.is_some() {
            continue; // checked against the character (run: check_character_outputs)
        }
        let f = Format::of(p)?;
        if c.target.skeleton.is_some() && f != Format::Glb {
            anyhow::bail!("{}: with --skeleton the output is the character file with the clips added, written as .glb; name it FILE.glb", p.display());
        }
    }
    let mut inputs: Vec<_> = c.rig.input().into_iter().chain(c.clips.iter().filter_map(|s| clip_input(s))).collect();
    if let Some(p) = &c.onto {
        inputs.push((p.clone(), format!("the --onto character {}", p.display())));
    }
    if let Some(s) = c.target.skeleton.as_ref().filter(|s| spinerig::retarget::Preset::parse(s).is_none()) {
        inputs.push((PathBuf::from(s), format!("the --skeleton file {s}")));
    }
    // The report is an output too: never over an input or another output.
    let outputs: Vec<PathBuf> = c.output.iter().cloned().chain(c.target.report.clone()).collect();
    spinerig::export::check_outputs(&outputs, &inputs)?;
    Ok(inputs)
}

/// Every clip resolved and planned on `rig` with its frame rate, its length and the total checked, and
/// every name unique.
fn plan_clips(c: &BakeCli, rig: &spinerig::rig::Rig, len: clip::Length) -> Result<Vec<(clip::Plan, u32)>> {
    let mut plans = Vec::new();
    let mut sizes = Vec::new();
    for spec in &c.clips {
        let clip = Clip::resolve(spec)?;
        let file = clip::source_label(spec);
        let mut plan = clip.plan(rig, &file)?;
        plan.set_extensions(&c.ext);
        let fps = c.timing.fps.unwrap_or_else(|| clip.default_fps());
        sizes.push(clip::check_run(&plan, fps, len, &TIMING_ORIGIN)?);
        plans.push((plan, fps));
    }
    clip::check_total(&sizes, "command line")?;
    let mut names = std::collections::HashSet::new();
    for (p, _) in &plans {
        if !names.insert(p.name.clone()) {
            anyhow::bail!("clip name `{}` is given twice; every animation in a file needs its own name (set `name` in the clip file)", p.name);
        }
    }
    Ok(plans)
}

/// Bakes every plan, with a progress bar per clip when `show` and the bake takes more than a moment.
fn bake_all(rig: &spinerig::rig::Rig, plans: &[(clip::Plan, u32)], len: clip::Length, show: bool) -> Result<Vec<clip::Animation>> {
    let mut animations = Vec::with_capacity(plans.len());
    for (plan, fps) in plans {
        let bar = ProgressBar::hidden();
        if show {
            bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} frames, {eta} left").expect("valid template").progress_chars("=> "));
            bar.set_message(plan.name.clone());
        }
        let started = std::time::Instant::now();
        let mut drawing = false;
        let anim = clip::bake_plan(rig, plan, *fps, len, &mut |done, total| {
            if show && !drawing && started.elapsed() > Duration::from_millis(300) {
                bar.set_draw_target(ProgressDrawTarget::stderr());
                bar.set_length(total as u64);
                drawing = true;
            }
            if drawing && (done % 64 == 0 || done == total) {
                bar.set_position(done as u64);
            }
        })?;
        bar.finish_and_clear();
        animations.push(anim);
    }
    Ok(animations)
}

/// `--onto`: the bound character with the clips added (and its correctives fitted and keyed if asked).
fn write_onto(c: &BakeCli, base: spinerig::character::GltfFile, rig: &spinerig::rig::Rig, animations: Vec<clip::Animation>) -> Result<()> {
    let mut doc = base.clone();
    let on = c.correctives == super::bind::YesNo::Yes;
    if on {
        spinerig::bind_gltf::add_correctives(&mut doc, rig)?;
    }
    for a in &animations {
        doc.add_vertebral(rig, a, on)?;
    }
    let pose = rig.rest_pose();
    super::bind::write_character(&doc, &c.output, || spinerig::bind_gltf::asset_of(&base, rig, &pose, animations.clone(), on), c.quiet)
}
