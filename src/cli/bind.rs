//! `spinerig bind CHARACTER -o OUT.glb`: the rig's vertebral chain put into a user's skinned character.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use spinerig::bind_gltf::{self, FileBindOptions};
use spinerig::character::GltfFile;
use spinerig::export::Format;

use super::common::RigArg;
use super::pose::print_written;
use super::retarget::flag_hint;

/// `--correctives`.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum YesNo {
    /// On.
    Yes,
    /// Off.
    No,
}

#[derive(Args, Debug)]
pub struct BindCli {
    /// The skinned humanoid character (.glb, or .gltf with its files beside it).
    #[arg(value_name = "CHARACTER.glb")]
    character: PathBuf,
    #[command(flatten)]
    rig: RigArg,
    /// The character's spine chain, bottom to top: the hips, the spine bones, the neck (or just
    /// HIPS,NECK); default: found from a VRM humanoid map or the usual bone names.
    #[arg(long, value_name = "HIPS,SPINE,...,NECK", value_delimiter = ',')]
    spine: Option<Vec<String>>,
    /// Add corrective morph targets (flex_<J> / ext_<J>) fitted to the character's mesh.
    #[arg(long, value_enum, value_name = "yes|no", default_value = "yes")]
    correctives: YesNo,
    /// Output file (.glb, or .vrm when the character is a VRM); may be given more than once.
    #[arg(short = 'o', long = "output", value_name = "OUT.glb", required = true)]
    output: Vec<PathBuf>,
    /// No summary.
    #[arg(long)]
    quiet: bool,
}

/// Whether `p` names a VRM file (`.vrm`, any case): a bound VRM character may be written so.
pub fn is_vrm(p: &std::path::Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("vrm"))
}

/// How a bound character is written to `p`: binary glTF for `.vrm` (a VRM file is a binary glTF with its
/// humanoid map), otherwise what the extension says.
fn character_format(p: &std::path::Path) -> Result<Format> {
    if is_vrm(p) { Ok(Format::Glb) } else { Ok(Format::of(p)?) }
}

/// Checks, before any work, that the bound character `doc` can be written to every output: `.glb`,
/// `.usda` when `usda` (`pose`/`bake --onto`; `bind` writes the file alone), and `.vrm` when `doc`
/// carries a VRM humanoid map. The error names the file and what to name it instead.
pub fn check_character_outputs(outputs: &[PathBuf], doc: &GltfFile, usda: bool) -> Result<()> {
    for p in outputs {
        if is_vrm(p) && doc.vrm_map().is_none() {
            anyhow::bail!("{}: the character has no VRM humanoid map, so it cannot be written as .vrm; name the output FILE.glb", p.display());
        }
        match character_format(p)? {
            Format::Glb => {}
            Format::Usda if usda => {}
            _ if usda => {
                anyhow::bail!("{}: a bound character is written as .glb or .usda (.vrm for a VRM); name the output FILE.glb or FILE.usda", p.display())
            }
            _ => anyhow::bail!("{}: a bound character is written as .glb (.vrm for a VRM); name the output FILE.glb", p.display()),
        }
    }
    Ok(())
}

/// Writes a bound character (`doc`, with its clips or pose already added) to every output (checked by
/// [`check_character_outputs`]): `.glb`/`.vrm` as the file itself, `.usda` as spinerig's asset of its
/// chain and merged mesh (`asset` builds it, once), all or none.
pub fn write_character(doc: &GltfFile, outputs: &[PathBuf], asset: impl FnOnce() -> spinerig::Result<spinerig::asset::Asset>, quiet: bool) -> Result<()> {
    check_character_outputs(outputs, doc, true)?;
    let bytes = doc.to_glb();
    let mut usd = None;
    let mut asset = Some(asset);
    let mut staged = Vec::new();
    for p in outputs {
        if character_format(p)? == Format::Usda {
            if usd.is_none() {
                usd = Some((asset.take().expect("built once"))()?);
            }
            staged.extend(spinerig::export::stage_file(p, usd.as_ref().expect("just built"))?);
        } else {
            staged.push(spinerig::io::stage(p, |w| w.write_all(&bytes).map_err(spinerig::io::write_error(p)))?);
        }
    }
    spinerig::io::commit(staged)?;
    if !quiet {
        for p in outputs {
            print_written(p)?;
        }
    }
    Ok(())
}

pub fn run(c: BindCli) -> Result<()> {
    let mut inputs: Vec<_> = c.rig.input().into_iter().collect();
    inputs.push((c.character.clone(), format!("the character {}", c.character.display())));
    spinerig::export::check_outputs(&c.output, &inputs)?;
    let rig = c.rig.load()?;
    let doc = GltfFile::read(&c.character)?;
    let opts = FileBindOptions { spine: c.spine.clone(), correctives: c.correctives == YesNo::Yes };
    check_character_outputs(&c.output, &doc, false)?;
    let (out, report) = bind_gltf::bind_file(&doc, &rig, &opts).map_err(flag_hint)?;
    let bytes = out.to_glb();
    let staged =
        c.output.iter().map(|p| spinerig::io::stage(p, |w| w.write_all(&bytes).map_err(spinerig::io::write_error(p)))).collect::<spinerig::Result<Vec<_>>>()?;
    spinerig::io::commit(staged)?;
    if !c.quiet {
        for p in &c.output {
            print_written(p)?;
        }
        println!(
            "  replaced {} by rig `{}`'s {} joints (scaled {:.3}{}); {} of {} vertices re-weighted, every other weight kept",
            report.replaced.join(", "),
            rig.name,
            rig.joints.len(),
            report.scale,
            if report.faces_back { ", turned to face -Z" } else { "" },
            report.vertices.0,
            report.vertices.1
        );
        let moved: Vec<String> = report.reparented.iter().map(|(b, c)| format!("{b} → {c}")).collect();
        println!("  re-parented: {}", moved.join(", "));
        for (a, b) in &report.renamed {
            println!("  renamed bone `{a}` to `{b}` (its name is a vertebral chain node's)");
        }
        if report.dropped_channels > 0 {
            println!("  dropped {} animation channels of the replaced bones (other bones keep theirs)", report.dropped_channels);
        }
        if report.correctives > 0 {
            println!("  {} corrective morph targets fitted to the mesh", report.correctives);
        }
    }
    Ok(())
}
