//! `spinerig pose`: bend the spine to a target (or keep the rest / `--current` pose) and write the
//! rigged, skinned torso asset, one file per `-o` (format by extension).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use spinerig::asset::{Asset, BodyKind};
use spinerig::export::Format;
use spinerig::torso::SkinMode;
use spinerig::{Angles, Dof};

use super::common::{BodyArgs, SolveArgs, parse_target, write_outputs};

/// `--skin`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SkinArg {
    /// Separate overlapping rings, one per vertebra, each bound rigidly to it (the paper's construction).
    Slices,
    /// One closed surface with weights blended across neighbouring slices.
    Smooth,
}

/// `--body`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BodyArg {
    /// The whole human figure (MakeHuman CC0 fitted to the rig's ANSUR II measurements), with neck,
    /// skull and limb bones at rest.
    Figure,
    /// The figure's torso only: cut at the neck, shoulders and hips, each cut capped (closed), on the
    /// vertebral chain alone.
    Torso,
}

impl From<BodyArg> for BodyKind {
    fn from(b: BodyArg) -> BodyKind {
        match b {
            BodyArg::Figure => BodyKind::Figure,
            BodyArg::Torso => BodyKind::TorsoCut,
        }
    }
}

impl From<SkinArg> for SkinMode {
    fn from(s: SkinArg) -> SkinMode {
        match s {
            SkinArg::Slices => SkinMode::Slices,
            SkinArg::Smooth => SkinMode::Smooth,
        }
    }
}

#[derive(Args, Debug)]
pub struct PoseCli {
    /// Target sums "F,A,L" in degrees (flexion, axial, lateral), e.g. --target -52,58,-7; without it the
    /// rest pose (or the --current pose) is written.
    #[arg(long, value_name = "F,A,L", allow_hyphen_values = true, value_parser = parse_target)]
    target: Option<Angles>,
    #[command(flatten)]
    solve: SolveArgs,
    #[command(flatten)]
    body: BodyArgs,
    /// How the torso slices are skinned.
    #[arg(long, value_enum, value_name = "slices|smooth", default_value = "smooth")]
    skin: SkinArg,
    /// Which body carries the spine: the whole figure or a torso only.
    #[arg(long = "body", value_enum, value_name = "figure|torso", default_value = "figure")]
    figure: BodyArg,
    /// Output file (.glb, .gltf with a .bin beside it, or .usda); may be given more than once.
    #[arg(short = 'o', long = "output", value_name = "FILE", required = true)]
    output: Vec<PathBuf>,
    /// Pose a character bound with `spinerig bind` instead of the built-in torso: the file is written
    /// back (.glb) with its vertebral joints in the pose, everything else as it was, or as .usda (its
    /// chain and merged mesh).
    #[arg(long, value_name = "BOUND.glb")]
    onto: Option<PathBuf>,
    /// With --onto: fit the corrective morphs to the character's mesh if it has none, and weight them.
    #[arg(long, value_enum, value_name = "yes|no", default_value = "yes", requires = "onto")]
    correctives: super::bind::YesNo,
}

pub fn run(c: PoseCli) -> Result<()> {
    // Check every extension before any work, so a typo fails fast and writes nothing.
    // With --onto, against the character (a .vrm needs its humanoid map).
    let onto = c.onto.as_ref().map(|p| spinerig::character::GltfFile::read(p)).transpose()?;
    match &onto {
        Some(doc) => super::bind::check_character_outputs(&c.output, doc, true)?,
        None => c.output.iter().try_for_each(|p| Format::of(p).map(drop))?,
    }
    let mut inputs: Vec<_> = c.solve.rig.input().into_iter().collect();
    if let Some(p) = &c.solve.current {
        inputs.push((p.clone(), format!("the --current pose {}", p.display())));
    }
    if let Some(p) = &c.onto {
        inputs.push((p.clone(), format!("the --onto character {}", p.display())));
    }
    spinerig::export::check_outputs(&c.output, &inputs)?;
    let rig = c.body.apply(c.solve.rig.load()?)?;
    let (rig, pose) = match c.target {
        Some(target) => {
            let (rig, r) = c.solve.solve_on(rig, target)?;
            for d in Dof::ALL {
                if !r.reached.get(d) {
                    eprintln!(
                        "note: {} target {:.2}° not reached: sum {:.2}°, capacity {:.2}° (writing the closest pose)",
                        d.name(),
                        r.target[d],
                        r.sum[d],
                        r.capacity[d]
                    );
                }
            }
            (rig, r.joints)
        }
        None => {
            let pose = c.solve.current(&rig)?;
            (rig, pose)
        }
    };
    if let Some(base) = onto {
        let mut doc = base.clone();
        let on = c.correctives == super::bind::YesNo::Yes;
        if on {
            spinerig::bind_gltf::add_correctives(&mut doc, &rig)?;
        }
        doc.set_pose(&rig, &pose)?;
        if on {
            doc.set_morph_weights(&rig, &pose);
        }
        return super::bind::write_character(&doc, &c.output, || spinerig::bind_gltf::asset_of(&base, &rig, &pose, Vec::new(), on), false);
    }
    let asset = Asset::with_body(rig, &pose, c.skin.into(), c.figure.into())?;
    write_outputs(&c.output, &inputs, &asset, false)
}

/// Prints `wrote FILE (N bytes)` on stdout.
pub fn print_written(p: &std::path::Path) -> Result<()> {
    let len = std::fs::metadata(p).with_context(|| format!("{}: written but cannot be read back", p.display()))?.len();
    println!("wrote {} ({len} bytes)", p.display());
    Ok(())
}
