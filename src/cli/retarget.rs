//! `bake … --skeleton`: the baked clips retargeted onto a preset skeleton or a character file's own spine.

use std::path::{Path, PathBuf};

use anyhow::Result;
use spinerig::asset::Animation;
use spinerig::character::GltfFile;
use spinerig::pose::Skeleton;
use spinerig::retarget::{self, Method, Preset};
use spinerig::torso::{SkinMode, TorsoMesh};
use spinerig::{Error, Rig};

use super::bake::SkeletonArgs;
use super::pose::print_written;

/// Adds the command-line spelling to library errors about the spine chain or the grouping.
pub fn flag_hint(e: Error) -> anyhow::Error {
    let hint = match &e {
        Error::Invalid { problems, .. } if problems.iter().any(|p| p.path.as_str() == "spine" || p.path.as_str().ends_with("humanoid")) => {
            " (--spine HIPS,SPINE,...,NECK, bottom to top)"
        }
        Error::Invalid { problems, .. } if problems.iter().any(|p| p.path.as_str() == "groups") => {
            " (--groups N,N,..., one count per spine bone, bottom to top)"
        }
        _ => "",
    };
    anyhow::anyhow!("{e}{hint}")
}

/// Retargets `animations` onto `target` and writes every output.
pub fn run(rig: &Rig, animations: &[Animation], target: &str, a: &SkeletonArgs, outputs: &[PathBuf], quiet: bool) -> Result<()> {
    let (mut doc, chain, groups) = match Preset::parse(target) {
        Some(p) => {
            if a.spine.is_some() {
                anyhow::bail!("--spine names the bones of a character file; the built-in skeleton `{}` has its own chain", p.name());
            }
            let (tree, chain) = p.skeleton(rig)?;
            let groups = a.groups.clone().unwrap_or_else(|| p.groups().to_vec());
            let fit = retarget::fit(rig, &tree, &chain, Some(&groups), p.name()).map_err(flag_hint)?;
            let torso = TorsoMesh::build(rig, &Skeleton::from_rig(rig), SkinMode::Smooth);
            let mesh = retarget::reskin_torso(&torso, &chain, &fit);
            (GltfFile::from_tree(&tree, Some(("torso", &mesh)), p.name()), chain, Some(groups))
        }
        None => {
            let path = Path::new(target);
            if !path.exists() {
                anyhow::bail!(
                    "--skeleton `{target}` is neither a built-in skeleton (mixamo, ue5, vrm, unity) nor an existing file; give one of those or the path of a .glb/.gltf character"
                );
            }
            let doc = GltfFile::read(path)?;
            let chain = doc.find_spine(a.spine.as_deref()).map_err(flag_hint)?;
            chain.check(&doc.tree, &doc.source).map_err(flag_hint)?;
            (doc, chain, a.groups.clone())
        }
    };
    let fit = retarget::fit(rig, &doc.tree, &chain, groups.as_deref(), &doc.source).map_err(flag_hint)?;
    let names = retarget::group_names(rig, &doc.tree, &chain, &fit);
    let mut reports = Vec::new();
    let mut lines = Vec::new();
    for anim in animations {
        let r = retarget::retarget(rig, anim, &doc.tree, &chain, &fit, Method::Chord);
        let composed = retarget::retarget(rig, anim, &doc.tree, &chain, &fit, Method::Compose);
        lines.push(format!(
            "  {}: {} frames; worst group end {:.2} mm from the vertebral chain (composing the groups: {:.1} mm), children {:.5}°",
            r.name,
            r.frames(),
            r.worst_end() * 1e3,
            composed.worst_end() * 1e3,
            r.worst_child()
        ));
        doc.add_retargeted(&r, &names);
        reports.push(r.report_json(&doc.tree));
    }
    for p in outputs {
        doc.write_glb(p)?;
        if !quiet {
            print_written(p)?;
        }
    }
    if let Some(rp) = &a.report {
        let groups: Vec<serde_json::Value> = names.iter().map(|(b, j)| serde_json::json!({"bone": b, "joints": j})).collect();
        let v = serde_json::json!({"skeleton": doc.source, "rig": rig.name, "groups": groups, "animations": reports});
        let text = serde_json::to_string_pretty(&v)?;
        spinerig::io::write_atomic(rp, |w| w.write_all(text.as_bytes()).map_err(spinerig::io::write_error(rp)))?;
    }
    if !quiet {
        let desc: Vec<String> = names.iter().map(|(b, j)| format!("{b} {}", j.len())).collect();
        println!("  retargeted onto {} ({}):", doc.source, desc.join(", "));
        for l in lines {
            println!("{l}");
        }
    }
    Ok(())
}
