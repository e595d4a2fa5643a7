//! Binding a user's glTF character to the vertebral chain (`spinerig bind`): its skinned meshes and
//! node tree are read, its spine chain found ([`GltfFile::find_spine`]), the rig's chain placed in the
//! mesh by [`bind::place`] (the placement and slice split the built-in body uses), and the file given
//! back with the chain in place of the spine bones; everything else is kept (see docs/design/character.md,
//! "Binding a character file").

use std::collections::{BTreeMap, HashMap, HashSet};

use glam::{DAffine3, DMat3, DMat4, DQuat, DVec3, Vec3};
use serde_json::{Value, json};

use crate::bind::{self, BindOptions, Bone, Character};
use crate::character::{GltfFile, push_accessor, push_view};
use crate::error::{Error, Result};
use crate::pose::Skeleton;
use crate::rig::Rig;
use crate::torso::{SkinMode, TorsoMesh};

const FLOAT: u64 = 5126;
const UNSIGNED_BYTE: u64 = 5121;
const UNSIGNED_SHORT: u64 = 5123;

/// What [`bind_file`] did, for the report the CLI prints.
#[derive(Clone, Debug, PartialEq)]
pub struct BindReport {
    /// The bones replaced by the chain (the hips and the spine bones), bottom to top.
    pub replaced: Vec<String>,
    /// The bones re-parented onto the chain: (bone, chain node).
    pub reparented: Vec<(String, String)>,
    /// Bones renamed because their names are vertebral chain names: (old, new).
    pub renamed: Vec<(String, String)>,
    /// Scale of the rig's chain to the character: its neck's height above its feet over the rig's top
    /// joint's (a torso without legs: its hips-to-neck length over the rig's sacrum-to-top-joint).
    pub scale: f64,
    /// Whether the character faces −Z (the chain was turned round to face it).
    pub faces_back: bool,
    /// Vertices whose weights changed (those with a share on the replaced bones) / all skinned vertices.
    pub vertices: (usize, usize),
    /// Corrective morph targets added (two per rig joint, or none).
    pub correctives: usize,
    /// Animation channels dropped because they drove a replaced bone.
    pub dropped_channels: usize,
}

/// How [`bind_file`] binds.
#[derive(Clone, Debug, Default)]
pub struct FileBindOptions {
    /// The chain from the hips to the neck by bone name (or just the hips and the neck); `None` finds it.
    pub spine: Option<Vec<String>>,
    /// Add the corrective morphs (`flex_<J>` / `ext_<J>`) fitted to the character's mesh.
    pub correctives: bool,
}

/// The blend at each seam of a character, as a fraction of the shorter neighbouring segment: one and a
/// half of it, so neighbouring blends overlap (the built-in body blends over 0.8). A narrower blend
/// folds the skin under the breasts of the MakeHuman test characters in the roll's deepest flexion (1
/// and 7 new folds at 0.8), and, with the planes half way to level, their belly (1 at 1.3).
const SEAM: f64 = 1.5;

/// How far a character's seam planes are turned from square to the chain towards level: the fraction of
/// the way to horizontal. Square to the curved chain (0) the planes of the lumbar and lower thoracic
/// joints cross in front of a belly 15 cm deep and fold it in the roll (62 new folds on the torso of the
/// VRM-named preset skeleton bound back); level (1) folds the MakeHuman test characters' flanks (3–6).
const SEAM_LEVEL: f64 = 0.5;

/// How far from the shoulder girdles' skin a character's torso skin rides the girdle's vertebra
/// ([`bind::ride_girdles`], the jump onto the girdle's vertebra), metres at the rig's scale. A 16 cm jump
/// folded the built-in figure bound as a file (12 new folds in the roll) and the MakeHuman test
/// characters (2–3); 12 cm leaves none on any of them over the clips. (The built-in figure itself slides
/// its skin along the chain instead, over [`crate::asset::GIRDLE_RADIUS`]: [`bind::slide_girdles`].)
const GIRDLE_RADIUS: f64 = 0.12;

fn bad(file: &str, field: impl Into<String>, problem: impl Into<String>) -> Error {
    Error::invalid(file, field, problem)
}

/// `rig` with every length of the chain (vertebrae, disks, the back depth, the sacrum and head
/// heights, the stature) multiplied by `s`; angles unchanged.
pub fn scaled_chain(rig: &Rig, s: f64) -> Rig {
    let mut r = rig.clone();
    for v in &mut r.vertebrae {
        v.size = v.size.map(|x| x * s);
    }
    for j in &mut r.joints {
        j.disk_height *= s;
    }
    let a = &mut r.anthropometry;
    a.stature *= s;
    a.sacrum_height *= s;
    a.head_height *= s;
    a.back_depth *= s;
    r
}

/// One skinned primitive as read: where its attributes are, its vertices at rest in world space.
struct Prim {
    mesh: usize,
    prim: usize,
    skin: usize,
    /// Per set `k`: the JOINTS_k and WEIGHTS_k accessor indices.
    sets: Vec<(usize, usize)>,
    /// Per vertex, per set, 4 (skin slot, weight) pairs as read.
    joints: Vec<Vec<[u16; 4]>>,
    weights: Vec<Vec<[f32; 4]>>,
    world: Vec<DVec3>,
    normals: Vec<DVec3>,
    indices: Vec<u32>,
    /// Bind space (POSITION) to world at rest, for offsets.
    to_world: DMat3,
}

/// The accessor's raw layout in buffer 0: (offset of element 0, stride, component type, normalized).
fn layout(json: &Value, acc: usize, src: &str) -> Result<(usize, usize, u64, bool)> {
    let a = &json["accessors"][acc];
    if a.get("sparse").is_some() {
        return Err(bad(src, format!("accessors[{acc}]"), "is a sparse skin attribute, which bind cannot rewrite; export the skin weights densely"));
    }
    let view = a["bufferView"].as_u64().ok_or_else(|| bad(src, format!("accessors[{acc}].bufferView"), "is missing on a skin attribute"))? as usize;
    let v = &json["bufferViews"][view];
    let ct = a["componentType"].as_u64().unwrap_or(0);
    let size = match ct {
        UNSIGNED_BYTE => 1,
        UNSIGNED_SHORT => 2,
        _ => 4,
    };
    let stride = v["byteStride"].as_u64().map_or(4 * size, |x| x as usize);
    let off = (v["byteOffset"].as_u64().unwrap_or(0) + a["byteOffset"].as_u64().unwrap_or(0)) as usize;
    Ok((off, stride, ct, a["normalized"].as_bool().unwrap_or(false)))
}

/// Facing: −Z when the feet (the lowest 4 % of the height) lie behind the hips, as the toes point
/// forward; `vrm0` (VRM 0.x, which faces −Z) decides when the feet cannot.
fn faces_back(points: &[DVec3], hips: DVec3, vrm0: bool) -> bool {
    let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.y), b.max(p.y)));
    let feet: Vec<f64> = points.iter().filter(|p| p.y < lo + 0.04 * (hi - lo)).map(|p| p.z).collect();
    let d = if feet.is_empty() { 0.0 } else { feet.iter().sum::<f64>() / feet.len() as f64 - hips.z };
    if d.abs() < 0.01 * (hi - lo) { vrm0 } else { d < 0.0 }
}

/// Reads every skinned primitive of `doc` with its vertices skinned at the nodes' rest transforms.
fn read_prims(doc: &GltfFile, world: &[DAffine3]) -> Result<Vec<Prim>> {
    let src = doc.source.as_str();
    let g = gltf::Gltf::from_slice(&doc.to_glb()).map_err(|e| bad(src, "(file)", format!("cannot be read back ({e})")))?;
    let mut out = Vec::new();
    let mut seen = HashSet::new();
    for node in g.nodes() {
        let (Some(mesh), Some(skin)) = (node.mesh(), node.skin()) else { continue };
        if !seen.insert((mesh.index(), skin.index())) {
            continue;
        }
        let (joints, skinning) = skin_matrices(doc, &skin, world)?;
        for p in mesh.primitives() {
            let at = PrimAt { mesh: mesh.index(), skin: skin.index(), joints: joints.len(), node_world: world[node.index()] };
            out.extend(read_prim(doc, &p, &at, &skinning)?);
        }
    }
    Ok(out)
}

/// Where a primitive is read: its mesh, its skin (and how many joints that has), its node's world rest.
struct PrimAt {
    mesh: usize,
    skin: usize,
    joints: usize,
    node_world: DAffine3,
}

/// A skin's joint nodes and, per joint, bind space to world at rest (`world[joint] · inverse bind`).
fn skin_matrices(doc: &GltfFile, skin: &gltf::Skin, world: &[DAffine3]) -> Result<(Vec<usize>, Vec<DMat4>)> {
    let buf = |_: gltf::Buffer| Some(doc.bin.as_slice());
    let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    let ibm: Vec<DMat4> = match skin.reader(buf).read_inverse_bind_matrices() {
        Some(m) => m.map(|c| DMat4::from_cols_array_2d(&c.map(|r| r.map(f64::from)))).collect(),
        None => vec![DMat4::IDENTITY; joints.len()],
    };
    if ibm.len() < joints.len() {
        return Err(bad(&doc.source, format!("skins[{}].inverseBindMatrices", skin.index()), "has fewer matrices than the skin has joints"));
    }
    let skinning = joints.iter().zip(&ibm).map(|(&j, m)| DMat4::from(world[j]) * *m).collect();
    Ok((joints, skinning))
}

/// One primitive with POSITION and at least one JOINTS_k/WEIGHTS_k set, or `None` without them.
fn read_prim(doc: &GltfFile, p: &gltf::Primitive, at: &PrimAt, skinning: &[DMat4]) -> Result<Option<Prim>> {
    let src = doc.source.as_str();
    let buf = |_: gltf::Buffer| Some(doc.bin.as_slice());
    let r = p.reader(buf);
    let Some(pos) = r.read_positions() else { return Ok(None) };
    let pos: Vec<DVec3> = pos.map(|x| DVec3::from(x.map(f64::from))).collect();
    let nor: Vec<DVec3> = r.read_normals().map(|n| n.map(|x| DVec3::from(x.map(f64::from))).collect()).unwrap_or_else(|| vec![DVec3::Y; pos.len()]);
    let mut sets = Vec::new();
    let (mut js, mut ws) = (Vec::new(), Vec::new());
    let attr = |name: String| p.attributes().find(|(s, _)| s.to_string() == name).map(|(_, a)| a.index());
    for set in 0.. {
        let (Some(ja), Some(wa)) = (attr(format!("JOINTS_{set}")), attr(format!("WEIGHTS_{set}"))) else { break };
        let (Some(j), Some(w)) = (r.read_joints(set), r.read_weights(set)) else { break };
        let j: Vec<[u16; 4]> = j.into_u16().collect();
        let w: Vec<[f32; 4]> = w.into_f32().collect();
        if j.len() != pos.len() || w.len() != pos.len() {
            return Err(bad(src, format!("meshes[{}].primitives[{}]", at.mesh, p.index()), "has skin attributes of another length than POSITION"));
        }
        if let Some(bad_slot) = j.iter().flatten().find(|&&s| s as usize >= at.joints) {
            return Err(bad(
                src,
                format!("meshes[{}].primitives[{}].attributes.JOINTS_{set}", at.mesh, p.index()),
                format!("names joint {bad_slot} but skin {} has {} joints", at.skin, at.joints),
            ));
        }
        sets.push((ja, wa));
        js.push(j);
        ws.push(w);
    }
    if sets.is_empty() {
        return Ok(None);
    }
    layout(&doc.json, sets[0].0, src)?;
    layout(&doc.json, sets[0].1, src)?;
    let (world, normals, joints_v, weights_v) = rest_vertices(&pos, &nor, &js, &ws, skinning, at.node_world);
    let indices: Vec<u32> = match r.read_indices() {
        Some(ix) => ix.into_u32().collect(),
        None => (0..pos.len() as u32).collect(),
    };
    let to_world = if at.joints > 0 { DMat3::from_mat4(skinning[0]) } else { DMat3::IDENTITY };
    Ok(Some(Prim {
        mesh: at.mesh,
        prim: p.index(),
        skin: at.skin,
        sets,
        joints: transpose(joints_v),
        weights: transpose(weights_v),
        world,
        normals,
        indices,
        to_world,
    }))
}

/// Rest-pose world positions and normals of a primitive's vertices, skinned by their `js`/`ws` sets
/// (`node_world` where a vertex has no weight), and its influences per vertex per set.
#[allow(clippy::type_complexity)]
fn rest_vertices(
    pos: &[DVec3],
    nor: &[DVec3],
    js: &[Vec<[u16; 4]>],
    ws: &[Vec<[f32; 4]>],
    skinning: &[DMat4],
    node_world: DAffine3,
) -> (Vec<DVec3>, Vec<DVec3>, Vec<Vec<[u16; 4]>>, Vec<Vec<[f32; 4]>>) {
    let n = pos.len();
    let mut wp = Vec::with_capacity(n);
    let mut wn = Vec::with_capacity(n);
    let mut joints_v = vec![Vec::new(); n];
    let mut weights_v = vec![Vec::new(); n];
    for i in 0..n {
        let mut m = DMat4::ZERO;
        let mut total = 0.0;
        for s in 0..js.len() {
            for k in 0..4 {
                let w = f64::from(ws[s][i][k]);
                if w > 0.0 {
                    m += skinning[js[s][i][k] as usize] * w;
                    total += w;
                }
            }
            joints_v[i].push(js[s][i]);
            weights_v[i].push(ws[s][i]);
        }
        let m = if total > 0.0 { m * (1.0 / total) } else { DMat4::from(node_world) };
        wp.push(m.transform_point3(pos[i]));
        wn.push(DMat3::from_mat4(m).mul_vec3(nor[i]).normalize_or(DVec3::Y));
    }
    (wp, wn, joints_v, weights_v)
}

/// Per vertex per set → per set per vertex.
fn transpose<T: Copy>(v: Vec<Vec<T>>) -> Vec<Vec<T>> {
    let sets = v.first().map_or(0, Vec::len);
    (0..sets).map(|s| v.iter().map(|x| x[s]).collect()).collect()
}

/// Decomposes an affine transform into glTF TRS fields on `node` (dropping `matrix` and identity parts).
fn set_trs(node: &mut Value, m: DAffine3) {
    let (s, r, t) = m.to_scale_rotation_translation();
    let o = node.as_object_mut().expect("a node is an object");
    for k in ["matrix", "translation", "rotation", "scale"] {
        o.remove(k);
    }
    if t.length() > 0.0 {
        o.insert("translation".into(), json!(t.as_vec3().to_array()));
    }
    let q = r.normalize().as_quat();
    if q != glam::Quat::IDENTITY {
        o.insert("rotation".into(), json!(q.to_array()));
    }
    if (s - DVec3::ONE).abs().max_element() > 1e-6 {
        o.insert("scale".into(), json!(s.as_vec3().to_array()));
    }
}

/// Binds the character `doc` to `rig`'s vertebral chain; see the module documentation. Errors name
/// the file and what was looked for: no skinned mesh, no recognisable spine chain (pass the bones),
/// no spine weights near the midline.
pub fn bind_file(doc: &GltfFile, rig: &Rig, opts: &FileBindOptions) -> Result<(GltfFile, BindReport)> {
    let src = doc.source.clone();
    if !doc.is_skinned() {
        return Err(bad(&src, "skins", "has no skinned mesh (no node with both a mesh and a skin); export the character with its armature and skin weights"));
    }
    let chain = doc.find_spine(opts.spine.as_deref())?;
    chain.check(&doc.tree, &src)?;
    let tree = &doc.tree;
    let world = tree.world_rest();
    let replaced: Vec<usize> = std::iter::once(chain.hips).chain(chain.spine.iter().copied()).collect();
    let prims = read_prims(doc, &world)?;
    if prims.is_empty() {
        return Err(bad(&src, "meshes", "has no skinned primitive with POSITION, JOINTS_0 and WEIGHTS_0; export the skin weights"));
    }

    let Fitted { turn, back, names, renamed, skins, rig_s, scale, placed, seams, skinned } = fit_character(doc, &chain, &replaced, &prims, &world, rig)?;
    let canon = |p: DVec3| turn.transform_point3(p);
    let n = rig_s.joints.len();
    let cw = placed.skeleton.pose_world(&rig_s.rest_pose());
    let unturn = turn.inverse();
    let chain_world: Vec<DAffine3> = (0..n + 2).map(|c| unturn * cw[c]).collect();

    // Chain nodes: the replaced nodes are reused (hips → sacrum, each spine bone → the joint nearest
    // its height), the others appended.
    let k = chain.spine.len();
    if k > n {
        return Err(bad(&src, "spine", format!("has {k} spine bones, more than rig `{}` has joints ({n}); name fewer", rig.name)));
    }
    let spine_y: Vec<f64> = chain.spine.iter().map(|&b| canon(world[b].translation).y).collect();
    let mut node_of = nearest_joints(chain.hips, &chain.spine, &spine_y, &cw, n);
    let mut out = doc.clone();
    add_chain_nodes(&mut out, &tree.names, &mut node_of, &renamed);

    // Re-parent the children of the replaced bones onto the vertebra at their level.
    let (kids, moved, reparented) = reparent_children(&mut out, tree, &world, &replaced, chain.neck, &placed, &names, &chain_world, turn);
    write_chain_nodes(&mut out, tree, &world, chain.hips, &placed, rig, &rig_s, &node_of, &kids, &chain_world);

    // Skins: the chain joined to every skin that held a replaced bone, with bind matrices that keep
    // the rest shape (chain node world⁻¹ · the skin's bind-to-world of its spine bone).
    let slot_of = join_skins(doc, &mut out, &skins, &replaced, &node_of[..=n], &world, &chain_world);

    // Weights: each vertex's share on the replaced bones split over the chain's slices, written into
    // the slots those bones held (then free slots, then a second set); every other pair kept as it was.
    let changed = split_weights(&mut out, &prims, &skins, &slot_of, &replaced, &skinned, &seams, &node_of, turn, &src)?;
    let total_vertices: usize = prims.iter().map(|p| p.world.len()).sum();

    // Animations: channels of replaced bones dropped, those of re-parented bones re-expressed in
    // their new parent's frame.
    let hips = HipsMotion { node: chain.hips, rest: tree.rest[chain.hips], e: world[chain.hips].inverse() * chain_world[0] };
    let dropped = retarget_animations(&mut out, &replaced, &moved, &hips);

    // Corrective morphs fitted to the character's mesh.
    let mut correctives = 0;
    if opts.correctives {
        let morphs = correctives_for(&rig_s, &placed.skeleton, &skinned, &placed.spine_weight);
        correctives = morphs.len();
        add_morphs(&mut out, &prims, &morphs, unturn);
    }
    let replaced_names: Vec<&str> = replaced.iter().map(|&i| tree.names[i].as_str()).collect();
    record_bind(&mut out, &json!({"rig": rig.name, "scale": scale, "replaced": replaced_names}));
    out.sync_buffer();
    let out = GltfFile::from_bytes(&out.to_glb(), &src, None)?;
    let report = BindReport {
        replaced: replaced.iter().map(|&i| tree.names[i].clone()).collect(),
        reparented,
        renamed,
        scale,
        faces_back: back,
        vertices: (changed, total_vertices),
        correctives,
        dropped_channels: dropped,
    };
    Ok((out, report))
}

/// A character fitted by [`fit_character`]: the canonical frame, its node names, the rig's chain scaled
/// to it and placed in it, and its merged mesh skinned on the placed skeleton.
struct Fitted {
    /// The canonical frame (a half turn about Y when the character faces −Z).
    turn: DAffine3,
    back: bool,
    /// Every node's name, clashes with the chain renamed, and the renames.
    names: Vec<String>,
    renamed: Vec<(String, String)>,
    skins: Vec<Vec<usize>>,
    rig_s: Rig,
    scale: f64,
    placed: bind::Placement,
    /// The seams splitting the spine weights over the placed chain.
    seams: CharacterSeams,
    /// The merged mesh on `placed.skeleton`, the girdle skin riding its vertebra.
    skinned: TorsoMesh,
}

/// Puts the character's bones and merged mesh in the canonical frame (+Y up, facing +Z), scales the
/// rig's chain to it and places it ([`bind::place`]); the skin next to the shoulder girdles rides the
/// girdle's vertebra, as on the built-in figure ([`bind::ride_girdles`]).
fn fit_character(doc: &GltfFile, chain: &crate::retarget::SpineChain, replaced: &[usize], prims: &[Prim], world: &[DAffine3], rig: &Rig) -> Result<Fitted> {
    let (src, tree) = (doc.source.as_str(), &doc.tree);
    let all: Vec<DVec3> = prims.iter().flat_map(|p| p.world.iter().copied()).collect();
    let vrm0 = doc.vrm_map() == Some(crate::character::VrmMap::V0);
    let back = faces_back(&all, world[chain.hips].translation, vrm0);
    let turn = if back { DAffine3::from_rotation_y(std::f64::consts::PI) } else { DAffine3::IDENTITY };
    let canon = |p: DVec3| turn.transform_point3(p);

    // Bones: every node, parents first; the mesh's influences on them.
    let (order, bone_of) = parents_first(tree);
    let skel0 = Skeleton::from_rig(rig);
    let (names, renamed) = rename_clashes(&tree.names, replaced, &skel0);
    let bones: Vec<Bone> = order.iter().map(|&i| Bone { name: names[i].clone(), parent: tree.parents[i].map(|p| bone_of[p]), rest: turn * world[i] }).collect();
    let skins = skin_joints(doc);
    let mesh = merge_prims(prims, &skins, &bone_of, turn, src)?;

    // Scale: the rig's top joint at the height of the character's neck above its feet.
    let neck = canon(world[chain.neck].translation);
    let hips = canon(world[chain.hips].translation);
    let Extent { floor, top, whole, scale } = fit_scale(&mesh, rig, &skel0, neck, hips, src)?;
    let rig_s = scaled_chain(rig, scale);
    let near_top: Vec<&Vec3> = mesh.positions.iter().filter(|p| f64::from(p.y) > top - 0.02 * scale).collect();
    let head_xz = near_top.iter().fold(DVec3::ZERO, |a, p| a + p.as_dvec3()) / near_top.len().max(1) as f64;
    let character = Character { mesh, bones };
    let spine_bones: Vec<usize> = replaced.iter().map(|&i| bone_of[i]).collect();
    let bopts = BindOptions {
        mode: SkinMode::Smooth,
        back_depth: rig_s.anthropometry.back_depth,
        sacrum_height: Some(if whole { floor + rig_s.anthropometry.sacrum_height } else { hips.y }),
        head_site: Some(DVec3::new(head_xz.x, top, head_xz.z)),
        // Only the slices re-parenting bones come from `place`'s seams; the weights split by CharacterSeams.
        seam: 1.0,
        lumbar_front: None,
    };
    let placed = bind::place(&character, &spine_bones, &rig_s, &bopts).map_err(|e| bad(src, "spine", format!("{e}")))?;
    let cw = placed.skeleton.pose_world(&rig_s.rest_pose());
    let seams = CharacterSeams::new(&cw, rig_s.joints.len());
    let mut skinned = seams.skin(&placed, &character.mesh);
    bind::ride_girdles(&placed.skeleton, &cw, &mut skinned, GIRDLE_RADIUS * scale);
    Ok(Fitted { turn, back, names, renamed, skins, rig_s, scale, placed, seams, skinned })
}

/// Appends a node for every chain node without one (`usize::MAX` in `node_of`, set to the new index)
/// after the file's nodes (`names`), and writes the renames of nodes whose names the chain uses.
fn add_chain_nodes(out: &mut GltfFile, names: &[String], node_of: &mut [usize], renamed: &[(String, String)]) {
    let mut next = names.len();
    for slot in node_of.iter_mut() {
        if *slot == usize::MAX {
            *slot = next;
            next += 1;
            out.json["nodes"].as_array_mut().expect("nodes").push(json!({}));
        }
    }
    for (old, new) in renamed {
        if let Some(node) = names.iter().position(|x| x == old) {
            out.json["nodes"][node]["name"] = json!(new);
        }
    }
}

/// Records what bind did in the default scene's `extras.spinerig_bind`.
fn record_bind(out: &mut GltfFile, info: &Value) {
    let scene = out.json["scene"].as_u64().unwrap_or(0) as usize;
    if let Some(sc) = out.json["scenes"].get_mut(scene) {
        if !sc["extras"].is_object() {
            sc["extras"] = json!({});
        }
        sc["extras"]["spinerig_bind"] = info.clone();
    }
}

/// Writes the chain's nodes (`node_of[c]` for chain node `c`): names, local transforms (the sacrum's
/// relative to the hips' old parent), children (the next joint, then the re-parented `kids`) and the
/// joints' limits and rests as extras.
#[allow(clippy::too_many_arguments)]
fn write_chain_nodes(
    out: &mut GltfFile,
    tree: &crate::retarget::NodeTree,
    world: &[DAffine3],
    hips: usize,
    placed: &bind::Placement,
    rig: &Rig,
    rig_s: &Rig,
    node_of: &[usize],
    kids: &BTreeMap<usize, Vec<usize>>,
    chain_world: &[DAffine3],
) {
    let n = rig_s.joints.len();
    let locals = placed.skeleton.local_rotations(&rig_s.rest_pose());
    for c in 0..n + 2 {
        let idx = node_of[c];
        let node = &mut out.json["nodes"][idx];
        if let Some(o) = node.as_object_mut() {
            for key in ["name", "children", "extras", "weights"] {
                o.remove(key);
            }
        }
        node["name"] = json!(placed.skeleton.names[c]);
        let local = if c == 0 {
            let parent = tree.parents[hips].map_or(DAffine3::IDENTITY, |p| world[p]);
            parent.inverse() * chain_world[0]
        } else {
            DAffine3::from_rotation_translation(locals[c], placed.skeleton.offsets[c])
        };
        set_trs(node, local);
        let mut children: Vec<usize> = kids.get(&c).cloned().unwrap_or_default();
        if c <= n {
            children.insert(0, node_of[c + 1]);
        }
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        node["extras"] = match placed.skeleton.joint_of_node(c) {
            Some(j) => json!({"limits": rig.joints[j].limits, "rest": rig.joints[j].rest, "limits_from_rest": rig.joints[j].limits_from_rest()}),
            None if c == n + 1 => json!({"site": "head"}),
            None => json!({}),
        };
        if node["extras"].as_object().is_some_and(|o| o.is_empty()) {
            node.as_object_mut().unwrap().remove("extras");
        }
    }
}

/// The character's height span and the rig's scale on it ([`fit_scale`]).
struct Extent {
    /// Lowest vertex height, canonical frame, metres.
    floor: f64,
    /// Highest vertex height, canonical frame, metres.
    top: f64,
    /// Whether the mesh is a whole figure (legs below the hips) rather than a torso alone.
    whole: bool,
    /// Character metres per rig metre.
    scale: f64,
}

/// The scale that puts the rig's top joint at the character's neck: for a whole figure (legs below the
/// hips) the neck's height above the feet sets it; for a torso alone the hips-to-neck length. Errors
/// when no standing humanoid would give that scale.
fn fit_scale(mesh: &TorsoMesh, rig: &Rig, skel0: &Skeleton, neck: DVec3, hips: DVec3, src: &str) -> Result<Extent> {
    let floor = mesh.positions.iter().map(|p| f64::from(p.y)).fold(f64::MAX, f64::min);
    let top = mesh.positions.iter().map(|p| f64::from(p.y)).fold(f64::MIN, f64::max);
    let rest = rig.rest_pose();
    let w0 = skel0.pose_world(&rest);
    let rig_top = w0[rig.joints.len()].translation.y;
    // A whole figure (legs below the hips): the neck's height above the feet sets the scale and the
    // sacrum sits at the rig's height above them; a torso alone: the hips-to-neck length sets it and
    // the sacrum sits at the hips.
    let whole = hips.y - floor > 0.8 * (neck.y - hips.y);
    let scale = if whole { (neck.y - floor) / rig_top } else { (neck.y - hips.y) / (rig_top - rig.anthropometry.sacrum_height) };
    if !(scale.is_finite() && scale > 0.05 && scale < 20.0) {
        return Err(bad(
            src,
            "spine",
            format!("puts the neck {:.3} m above the feet, which no standing humanoid has; check the chain and the file's units", neck.y - floor),
        ));
    }
    Ok(Extent { floor, top, whole, scale })
}

/// Chain node → glTF node: the hips become the sacrum and each spine bone (heights `spine_y` in the
/// canonical frame) the joint nearest its height, in order; other chain nodes are `usize::MAX` (new).
fn nearest_joints(hips: usize, spine: &[usize], spine_y: &[f64], cw: &[DAffine3], n: usize) -> Vec<usize> {
    let k = spine.len();
    let mut node_of = vec![usize::MAX; n + 2];
    node_of[0] = hips;
    let mut lowest = 1;
    for (i, (&b, &y)) in spine.iter().zip(spine_y).enumerate() {
        let hi = n - (k - 1 - i);
        let c = (lowest..=hi).min_by(|&a, &c| (cw[a].translation.y - y).abs().total_cmp(&(cw[c].translation.y - y).abs())).unwrap_or(lowest);
        node_of[c] = b;
        lowest = c + 1;
    }
    node_of
}

/// Re-parents the kept children of the replaced bones onto the chain node at their level (the neck on
/// the top joint), keeping their world rest transforms; returns the children per chain node, each
/// moved child's old parent rest relative to its new parent, and the (child, vertebra) names.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn reparent_children(
    out: &mut GltfFile,
    tree: &crate::retarget::NodeTree,
    world: &[DAffine3],
    replaced: &[usize],
    neck: usize,
    placed: &bind::Placement,
    names: &[String],
    chain_world: &[DAffine3],
    turn: DAffine3,
) -> (BTreeMap<usize, Vec<usize>>, HashMap<usize, DAffine3>, Vec<(String, String)>) {
    let n = chain_world.len() - 2;
    let canon = |p: DVec3| turn.transform_point3(p);
    let mut kids: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    let mut reparented = Vec::new();
    let mut moved: HashMap<usize, DAffine3> = HashMap::new();
    for &r in replaced {
        for ch in tree.children(r) {
            if replaced.contains(&ch) {
                continue;
            }
            // The neck hangs on the top joint (as in the built-in body), other bones on their level's slice.
            let c = if ch == neck { n } else { placed.slice(canon(world[ch].translation)).min(n) };
            kids.entry(c).or_default().push(ch);
            set_trs(&mut out.json["nodes"][ch], chain_world[c].inverse() * world[ch]);
            moved.insert(ch, chain_world[c].inverse() * world[r]);
            reparented.push((names[ch].clone(), placed.skeleton.names[c].clone()));
        }
    }
    (kids, moved, reparented)
}

/// Every node of `tree`, parents before children, and each node's place in that order.
fn parents_first(tree: &crate::retarget::NodeTree) -> (Vec<usize>, Vec<usize>) {
    let nn = tree.names.len();
    let mut order = Vec::with_capacity(nn);
    let mut stack: Vec<usize> = (0..nn).filter(|&i| tree.parents[i].is_none()).rev().collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(tree.children(i).into_iter().rev());
    }
    let mut bone_of = vec![usize::MAX; nn];
    for (b, &i) in order.iter().enumerate() {
        bone_of[i] = b;
    }
    (order, bone_of)
}

/// The nodes' names with every kept node whose name the chain uses renamed `NAME_bone` (`_bone2`, …
/// when taken), and the (old, new) pairs.
fn rename_clashes(names: &[String], replaced: &[usize], chain: &Skeleton) -> (Vec<String>, Vec<(String, String)>) {
    let mut renamed = Vec::new();
    let mut names: Vec<String> = names.to_vec();
    let taken: HashSet<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
    for (i, name) in names.iter_mut().enumerate() {
        if !replaced.contains(&i) && chain.find(name).is_some() {
            let mut new = format!("{name}_bone");
            let mut k = 2;
            while taken.contains(&new.to_ascii_lowercase()) {
                new = format!("{name}_bone{k}");
                k += 1;
            }
            renamed.push((name.clone(), new.clone()));
            *name = new;
        }
    }
    (names, renamed)
}

/// The skinned primitives as one mesh in the canonical frame (`turn`), its influences (the four
/// heaviest of every set) naming bones in parents-first order (`bone_of`).
fn merge_prims(prims: &[Prim], skins: &[Vec<usize>], bone_of: &[usize], turn: DAffine3, src: &str) -> Result<TorsoMesh> {
    let canon = |p: DVec3| turn.transform_point3(p);
    let mut mesh = TorsoMesh { positions: vec![], normals: vec![], uvs: vec![], indices: vec![], joints: vec![], weights: vec![] };
    for p in prims {
        let base = mesh.positions.len() as u32;
        mesh.indices.extend(p.indices.iter().map(|i| i + base));
        for v in 0..p.world.len() {
            mesh.positions.push(canon(p.world[v]).as_vec3());
            mesh.normals.push(turn.transform_vector3(p.normals[v]).as_vec3());
            let mut inf: Vec<(usize, f32)> = Vec::new();
            for s in 0..p.sets.len() {
                for k in 0..4 {
                    let w = p.weights[s][v][k];
                    if w > 0.0 {
                        inf.push((bone_of[skins[p.skin][p.joints[s][v][k] as usize]], w));
                    }
                }
            }
            inf.sort_by(|a, b| b.1.total_cmp(&a.1));
            let mut j = [0u16; 4];
            let mut w = [0f32; 4];
            for (k, &(b, x)) in inf.iter().take(4).enumerate() {
                j[k] = u16::try_from(b).map_err(|_| bad(src, "nodes", "has more than 65 535 nodes"))?;
                w[k] = x;
            }
            mesh.joints.push(j);
            mesh.weights.push(w);
        }
    }
    Ok(mesh)
}

/// Joins the chain (`chain_nodes`, sacrum to the top joint) to every skin that held a replaced bone, with
/// bind matrices that keep the rest shape; returns per skin its joint slot of each node.
fn join_skins(
    doc: &GltfFile,
    out: &mut GltfFile,
    skins: &[Vec<usize>],
    replaced: &[usize],
    chain_nodes: &[usize],
    world: &[DAffine3],
    chain_world: &[DAffine3],
) -> Vec<HashMap<usize, usize>> {
    let mut slot_of: Vec<HashMap<usize, usize>> = Vec::new();
    let json_skins = doc.json["skins"].as_array().cloned().unwrap_or_default();
    for (si, s) in json_skins.iter().enumerate() {
        let mut joints = skins[si].clone();
        let mut map: HashMap<usize, usize> = joints.iter().enumerate().map(|(k, &j)| (j, k)).collect();
        let Some(spine_slot) = joints.iter().position(|&j| replaced.contains(&j)) else {
            slot_of.push(map);
            continue;
        };
        let ibm_old: Vec<DMat4> = match s["inverseBindMatrices"].as_u64() {
            Some(a) => read_mat4(doc, a as usize, joints.len()),
            None => vec![DMat4::IDENTITY; joints.len()],
        };
        let bind_to_world = DMat4::from(world[joints[spine_slot]]) * ibm_old[spine_slot];
        for &c in chain_nodes {
            if let std::collections::hash_map::Entry::Vacant(e) = map.entry(c) {
                e.insert(joints.len());
                joints.push(c);
            }
        }
        let ibm: Vec<f32> = joints
            .iter()
            .enumerate()
            .flat_map(|(k, &j)| {
                let m = match chain_nodes.iter().position(|&x| x == j) {
                    Some(c) => DMat4::from(chain_world[c].inverse()) * bind_to_world,
                    None => ibm_old[k],
                };
                m.as_mat4().to_cols_array()
            })
            .collect();
        let v = push_view(&mut out.json, &mut out.bin, &f32_bytes(&ibm), None);
        let a = push_accessor(&mut out.json, v, FLOAT as u32, joints.len(), "MAT4", None);
        out.json["skins"][si]["joints"] = json!(joints);
        out.json["skins"][si]["inverseBindMatrices"] = json!(a);
        slot_of.push(map);
    }
    slot_of
}

/// Splits each vertex's share on the replaced bones over the chain's nodes in the proportions
/// `skinned` (the merged mesh on the placed skeleton: the slices, the girdle ride) gives them, written
/// into the slots those bones held (then free slots, then a second set); every other pair is kept.
/// Returns the number of vertices changed.
#[allow(clippy::too_many_arguments)]
fn split_weights(
    out: &mut GltfFile,
    prims: &[Prim],
    skins: &[Vec<usize>],
    slot_of: &[HashMap<usize, usize>],
    replaced: &[usize],
    skinned: &TorsoMesh,
    seams: &CharacterSeams,
    node_of: &[usize],
    turn: DAffine3,
    src: &str,
) -> Result<usize> {
    let n = seams.planes.len();
    let mut changed = 0;
    let mut split = Vec::new();
    let mut done_acc = HashSet::new();
    let mut base = 0;
    for p in prims {
        let first = base;
        base += p.world.len();
        if !done_acc.insert(p.sets[0]) {
            continue;
        }
        let old_joints = &skins[p.skin];
        let slot = &slot_of[p.skin];
        let nv = p.world.len();
        let mut new_sets: Vec<Vec<([u16; 4], [f32; 4])>> = (0..p.sets.len()).map(|s| (0..nv).map(|v| (p.joints[s][v], p.weights[s][v])).collect()).collect();
        for v in 0..nv {
            let mut share = 0.0f64;
            let mut free: Vec<(usize, usize)> = Vec::new();
            for (s, set) in new_sets.iter().enumerate() {
                for k in 0..4 {
                    let (j, w) = (set[v].0[k] as usize, set[v].1[k]);
                    let spine = w > 0.0 && s < p.sets.len() && old_joints.get(j).is_some_and(|o| replaced.contains(o));
                    if spine {
                        share += f64::from(w);
                    }
                    if spine || w <= 0.0 {
                        free.push((s, k));
                    }
                }
            }
            if share <= 0.0 {
                continue;
            }
            changed += 1;
            let (js, ws) = (skinned.joints[first + v], skinned.weights[first + v]);
            split.clear();
            split.extend((0..4).filter(|&k| js[k] as usize <= n && ws[k] > 0.0).map(|k| (js[k] as usize, f64::from(ws[k]))));
            if split.is_empty() {
                seams.split(turn.transform_point3(p.world[v]), &mut split);
            }
            split.sort_by(|a, b| b.1.total_cmp(&a.1));
            if free.len() < split.len() && new_sets.len() < 2 {
                new_sets.push(vec![([0; 4], [0.0; 4]); nv]);
                free.extend((0..4).map(|k| (1, k)));
            }
            let used = split.len().min(free.len());
            let total: f64 = split[..used].iter().map(|x| x.1).sum();
            for &(s, k) in &free {
                new_sets[s][v] = (new_sets[s][v].0, new_sets[s][v].1);
                new_sets[s][v].0[k] = 0;
                new_sets[s][v].1[k] = 0.0;
            }
            let mut acc = 0.0f32;
            for (q, &(c, ws)) in split[..used].iter().enumerate() {
                let (s, k) = free[q];
                let w = if q + 1 == used { share as f32 - acc } else { (share * ws / total) as f32 };
                acc += w;
                new_sets[s][v].0[k] = slot[&node_of[c]] as u16;
                new_sets[s][v].1[k] = w;
            }
        }
        write_sets(out, p, &new_sets, src)?;
    }
    Ok(changed)
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn read_mat4(doc: &GltfFile, acc: usize, count: usize) -> Vec<DMat4> {
    let Ok((off, stride, _, _)) = layout(&doc.json, acc, &doc.source) else { return vec![DMat4::IDENTITY; count] };
    let stride = if stride == 16 { 64 } else { stride };
    (0..count)
        .map(|k| {
            let b = off + k * stride;
            let mut c = [0f64; 16];
            for (q, x) in c.iter_mut().enumerate() {
                let s = b + 4 * q;
                *x = doc.bin.get(s..s + 4).map_or(0.0, |v| f64::from(f32::from_le_bytes(v.try_into().unwrap())));
            }
            DMat4::from_cols_array(&c)
        })
        .collect()
}

/// Writes the new skin sets of `p`: set 0 in place (same component types, so untouched vertices keep
/// their bytes) unless its joint type cannot hold the new slots; a second set as new accessors.
fn write_sets(out: &mut GltfFile, p: &Prim, sets: &[Vec<([u16; 4], [f32; 4])>], src: &str) -> Result<()> {
    let max_slot = sets.iter().flatten().flat_map(|x| x.0).max().unwrap_or(0);
    for (s, set) in sets.iter().enumerate() {
        let existing = p.sets.get(s).copied();
        let (mut jt, mut wt) = (UNSIGNED_SHORT, FLOAT);
        if let Some((ja, wa)) = existing {
            let (joff, jstride, jct, _) = layout(&out.json, ja, src)?;
            let (woff, wstride, wct, _) = layout(&out.json, wa, src)?;
            if jct == UNSIGNED_BYTE && max_slot > 255 {
                jt = UNSIGNED_SHORT;
                wt = wct;
            } else {
                let (jsize, wsize) = (comp_size(jct), comp_size(wct));
                let last = set.len().saturating_sub(1);
                if joff + last * jstride + 4 * jsize > out.bin.len() || woff + last * wstride + 4 * wsize > out.bin.len() {
                    return Err(bad(src, format!("accessors[{ja}]"), "reaches past the end of its buffer; re-export the file"));
                }
                for (v, (j, w)) in set.iter().enumerate() {
                    let q = quantize(w, wct);
                    for (k, &x) in j.iter().enumerate() {
                        // A weight that rounds to zero in the file's type names joint 0, as glTF asks.
                        let x = if q[k][..wsize].iter().all(|&b| b == 0) { 0 } else { x };
                        let at = joff + v * jstride + jsize * k;
                        match jct {
                            UNSIGNED_BYTE => out.bin[at] = x as u8,
                            _ => out.bin[at..at + 2].copy_from_slice(&x.to_le_bytes()),
                        }
                    }
                    for (k, raw) in q.iter().enumerate() {
                        let at = woff + v * wstride + wsize * k;
                        out.bin[at..at + wsize].copy_from_slice(&raw[..wsize]);
                    }
                }
                continue;
            }
        }
        // A new accessor pair (a second set, or joints widened to 16 bits).
        let jb: Vec<u8> = set
            .iter()
            .flat_map(|(j, w)| {
                let q = quantize(w, wt);
                let j: Vec<u16> = (0..4).map(|k| if q[k][..comp_size(wt)].iter().all(|&b| b == 0) { 0 } else { j[k] }).collect();
                j.iter().flat_map(|x| if jt == UNSIGNED_BYTE { vec![*x as u8] } else { x.to_le_bytes().to_vec() }).collect::<Vec<u8>>()
            })
            .collect();
        let jv = push_view(&mut out.json, &mut out.bin, &jb, Some(34962));
        let ja = push_accessor(&mut out.json, jv, jt as u32, set.len(), "VEC4", None);
        let wb: Vec<u8> = set.iter().flat_map(|(_, w)| quantize(w, wt).into_iter().flat_map(move |b| b[..comp_size(wt)].to_vec())).collect();
        let wv = push_view(&mut out.json, &mut out.bin, &wb, Some(34962));
        let wa = push_accessor(&mut out.json, wv, wt as u32, set.len(), "VEC4", None);
        if wt != FLOAT {
            out.json["accessors"][wa]["normalized"] = json!(true);
        }
        let attrs = &mut out.json["meshes"][p.mesh]["primitives"][p.prim]["attributes"];
        attrs[format!("JOINTS_{s}")] = json!(ja);
        attrs[format!("WEIGHTS_{s}")] = json!(wa);
    }
    Ok(())
}

fn comp_size(ct: u64) -> usize {
    match ct {
        UNSIGNED_BYTE => 1,
        UNSIGNED_SHORT => 2,
        _ => 4,
    }
}

/// Four weights as raw little-endian components of type `ct` (normalized integers sum exactly to
/// their rounded total: the largest takes the rounding).
fn quantize(w: &[f32; 4], ct: u64) -> [[u8; 4]; 4] {
    let mut out = [[0u8; 4]; 4];
    match ct {
        UNSIGNED_BYTE | UNSIGNED_SHORT => {
            let max = if ct == UNSIGNED_BYTE { 255.0 } else { 65535.0 };
            let total = (w.iter().sum::<f32>() * max).round() as i64;
            let mut q: Vec<i64> = w.iter().map(|x| (x * max).round() as i64).collect();
            let big = (0..4).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0);
            q[big] += total - q.iter().sum::<i64>();
            for k in 0..4 {
                let v = q[k].clamp(0, max as i64) as u32;
                out[k] = v.to_le_bytes();
            }
        }
        _ => {
            for k in 0..4 {
                out[k] = w[k].to_le_bytes();
            }
        }
    }
    out
}

/// Reads the float components of an accessor (any layout) as f32s, `width` per element.
fn read_floats(out: &GltfFile, acc: usize, width: usize) -> Vec<f32> {
    let a = &out.json["accessors"][acc];
    let count = a["count"].as_u64().unwrap_or(0) as usize;
    let Ok((off, stride, _, _)) = layout(&out.json, acc, &out.source) else { return vec![0.0; count * width] };
    let stride = if out.json["bufferViews"][a["bufferView"].as_u64().unwrap_or(0) as usize]["byteStride"].is_u64() { stride } else { 4 * width };
    (0..count)
        .flat_map(|k| (0..width).map(move |q| (k, q)))
        .map(|(k, q)| {
            let s = off + k * stride + 4 * q;
            out.bin.get(s..s + 4).map_or(0.0, |v| f32::from_le_bytes(v.try_into().unwrap()))
        })
        .collect()
}

/// The hips' own motion carried onto the `sacrum` that replaces them (the same node): `sacrum(τ) =
/// hips(τ) · E`, `E` = the hips' world rest⁻¹ · the sacrum's, so the chain moves as the hips did (root
/// motion kept, VRM allowing translation keys on the hips alone).
struct HipsMotion {
    node: usize,
    /// The hips' rest transform relative to their parent.
    rest: crate::retarget::Trs,
    e: DAffine3,
}

/// Keys of a LINEAR or STEP sampler with float output: times, values (`width` per key), whether STEP.
fn sampler_keys(out: &GltfFile, sampler: &Value, width: usize) -> Option<(Vec<f32>, Vec<f32>, bool)> {
    let interp = sampler["interpolation"].as_str().unwrap_or("LINEAR");
    let (input, output) = (sampler["input"].as_u64()? as usize, sampler["output"].as_u64()? as usize);
    if interp == "CUBICSPLINE" || out.json["accessors"][output]["componentType"].as_u64() != Some(FLOAT) {
        return None;
    }
    let (t, v) = (read_floats(out, input, 1), read_floats(out, output, width));
    (!t.is_empty() && v.len() == t.len() * width).then_some((t, v, interp == "STEP"))
}

/// The key values at time `tau` (clamped to the keys), interpolated as the sampler does (slerp for
/// rotations, `width` 4).
fn sample_at(keys: &(Vec<f32>, Vec<f32>, bool), tau: f32, width: usize) -> Vec<f64> {
    let (t, v, step) = keys;
    let at = |k: usize| -> Vec<f64> { v[k * width..(k + 1) * width].iter().map(|&x| f64::from(x)).collect() };
    let k = t.partition_point(|&x| x <= tau);
    if k == 0 {
        return at(0);
    }
    if k == t.len() || *step {
        return at(k - 1);
    }
    let u = f64::from((tau - t[k - 1]) / (t[k] - t[k - 1]).max(f32::MIN_POSITIVE));
    let (a, b) = (at(k - 1), at(k));
    if width == 4 {
        let (qa, qb) = (DQuat::from_slice(&a), DQuat::from_slice(&b));
        return qa.slerp(qb, u).to_array().to_vec();
    }
    a.iter().zip(&b).map(|(x, y)| x + (y - x) * u).collect()
}

impl HipsMotion {
    /// The hips' rotation and translation channels of `anim` re-expressed on the sacrum: the rotation
    /// keys times `E`'s rotation, the translation at every key of either (`t + R · (S ∘ E.t)`). `None`
    /// when the hips have neither or a CUBICSPLINE one (their channels are then dropped).
    fn channels(&self, out: &mut GltfFile, anim: &Value, samplers: &[Value]) -> Option<Vec<(&'static str, Value)>> {
        let find = |path: &str| -> Option<&Value> {
            let ch = anim["channels"].as_array()?.iter().find(|c| c["target"]["node"].as_u64() == Some(self.node as u64) && c["target"]["path"] == path)?;
            samplers.get(ch["sampler"].as_u64()? as usize)
        };
        let (rs, ts) = (find("rotation"), find("translation"));
        if rs.is_none() && ts.is_none() {
            return None;
        }
        let rot = match rs {
            Some(s) => Some(sampler_keys(out, s, 4)?),
            None => None,
        };
        let tra = match ts {
            Some(s) => Some(sampler_keys(out, s, 3)?),
            None => None,
        };
        let (_, er, et) = self.e.to_scale_rotation_translation();
        let arm = self.rest.scale * et;
        let mut result = Vec::new();
        let mut times: Vec<f32> = rot.iter().chain(&tra).flat_map(|k| k.0.iter().copied()).collect();
        times.sort_by(f32::total_cmp);
        times.dedup();
        let r_at = |tau: f32| rot.as_ref().map_or(self.rest.rotation, |k| DQuat::from_slice(&sample_at(k, tau, 4)).normalize());
        let t_at = |tau: f32| tra.as_ref().map_or(self.rest.translation, |k| DVec3::from_slice(&sample_at(k, tau, 3)));
        let step = rot.iter().chain(&tra).all(|k| k.2);
        let interp = if step { "STEP" } else { "LINEAR" };
        if let Some(k) = &rot {
            let vals: Vec<f32> =
                k.1.chunks(4)
                    .flat_map(|c| (DQuat::from_slice(&c.iter().map(|&x| f64::from(x)).collect::<Vec<_>>()) * er).normalize().as_quat().to_array())
                    .collect();
            result.push(("rotation", self.sampler(out, &k.0, &vals, "VEC4", if k.2 { "STEP" } else { "LINEAR" })));
        }
        let vals: Vec<f32> = times.iter().flat_map(|&tau| (t_at(tau) + r_at(tau) * arm).as_vec3().to_array()).collect();
        result.push(("translation", self.sampler(out, &times, &vals, "VEC3", interp)));
        Some(result)
    }

    /// A new sampler over `times` (seconds) and `vals`.
    fn sampler(&self, out: &mut GltfFile, times: &[f32], vals: &[f32], kind: &str, interp: &str) -> Value {
        let tv = push_view(&mut out.json, &mut out.bin, &f32_bytes(times), None);
        let bounds = (vec![f64::from(times[0])], vec![f64::from(*times.last().unwrap())]);
        let ta = push_accessor(&mut out.json, tv, FLOAT as u32, times.len(), "SCALAR", Some(bounds));
        let vv = push_view(&mut out.json, &mut out.bin, &f32_bytes(vals), None);
        let va = push_accessor(&mut out.json, vv, FLOAT as u32, times.len(), kind, None);
        json!({"input": ta, "output": va, "interpolation": interp})
    }
}

/// Drops the channels that drove a replaced node, re-expresses those of re-parented nodes (`moved`:
/// node → new parent rest⁻¹ · old parent rest), removes animations left empty. Returns the channels dropped.
fn retarget_animations(out: &mut GltfFile, replaced: &[usize], moved: &HashMap<usize, DAffine3>, hips: &HipsMotion) -> usize {
    let Some(anims) = out.json["animations"].as_array().cloned() else { return 0 };
    let mut dropped = 0;
    let mut kept = Vec::new();
    for mut a in anims {
        let samplers = a["samplers"].as_array().cloned().unwrap_or_default();
        let mut new_samplers = Vec::new();
        let mut channels = Vec::new();
        let carried = hips.channels(out, &a, &samplers);
        for ch in a["channels"].as_array().cloned().unwrap_or_default() {
            let node = ch["target"]["node"].as_u64().map(|x| x as usize);
            let path = ch["target"]["path"].as_str().unwrap_or_default().to_string();
            if node == Some(hips.node) && carried.is_some() && path != "scale" {
                continue;
            }
            if node.is_some_and(|n| replaced.contains(&n)) {
                dropped += 1;
                continue;
            }
            let Some(mut sampler) = ch["sampler"].as_u64().and_then(|s| samplers.get(s as usize)).cloned() else { continue };
            if let Some(d) = node.and_then(|n| moved.get(&n)) {
                let acc = sampler["output"].as_u64().unwrap_or(0) as usize;
                let (width, is_rot) = match path.as_str() {
                    "rotation" => (4, true),
                    "translation" => (3, false),
                    _ => (0, false),
                };
                if width > 0 && out.json["accessors"][acc]["componentType"].as_u64() == Some(FLOAT) {
                    let vals = read_floats(out, acc, width);
                    let (_, dq, _) = d.to_scale_rotation_translation();
                    let new: Vec<f32> = vals
                        .chunks(width)
                        .flat_map(|c| {
                            if is_rot {
                                (dq * DQuat::from_array([c[0], c[1], c[2], c[3]].map(f64::from))).normalize().as_quat().to_array().to_vec()
                            } else {
                                d.transform_point3(DVec3::new(c[0].into(), c[1].into(), c[2].into())).as_vec3().to_array().to_vec()
                            }
                        })
                        .collect();
                    let count = vals.len() / width;
                    let v = push_view(&mut out.json, &mut out.bin, &f32_bytes(&new), None);
                    let kind = if is_rot { "VEC4" } else { "VEC3" };
                    let a2 = push_accessor(&mut out.json, v, FLOAT as u32, count, kind, None);
                    sampler["output"] = json!(a2);
                }
            }
            let mut ch = ch.clone();
            ch["sampler"] = json!(new_samplers.len());
            new_samplers.push(sampler);
            channels.push(ch);
        }
        for (path, sampler) in carried.unwrap_or_default() {
            channels.push(json!({"sampler": new_samplers.len(), "target": {"node": hips.node, "path": path}}));
            new_samplers.push(sampler);
        }
        if channels.is_empty() {
            continue;
        }
        a["channels"] = json!(channels);
        a["samplers"] = json!(new_samplers);
        kept.push(a);
    }
    if kept.is_empty() {
        out.json.as_object_mut().unwrap().remove("animations");
    } else {
        out.json["animations"] = json!(kept);
    }
    dropped
}

/// Adds the corrective morphs to every mesh of `prims` (sparse POSITION targets in each primitive's
/// bind space, named in `extras.targetNames`, default weight 0), and widens the `weights` channels of
/// existing animations with zeros for them.
fn add_morphs(out: &mut GltfFile, prims: &[Prim], morphs: &[crate::corrective::Morph], unturn: DAffine3) {
    let names: Vec<String> = morphs.iter().map(|m| m.name.clone()).collect();
    let mut meshes_done: BTreeMap<usize, usize> = BTreeMap::new();
    let mut base = 0;
    for p in prims {
        let prim = &out.json["meshes"][p.mesh]["primitives"][p.prim];
        let old = prim["targets"].as_array().map_or(0, Vec::len);
        meshes_done.insert(p.mesh, old);
        // The range of merged-mesh vertices this primitive holds.
        let targets = sparse_targets(out, p, base..base + p.world.len(), morphs, unturn);
        base += p.world.len();
        let prim = &mut out.json["meshes"][p.mesh]["primitives"][p.prim];
        let mut all = prim["targets"].as_array().cloned().unwrap_or_default();
        all.extend(targets);
        prim["targets"] = json!(all);
    }
    let added = morphs.len();
    for (&mi, &old) in &meshes_done {
        name_targets(out, mi, old, &names[..added]);
        pad_unskinned_prims(out, mi, old + added);
        pad_weight_channels(out, mi, old, added);
    }
}

/// One sparse POSITION target per morph for primitive `p` (merged-mesh vertices `r`), in its bind
/// space (the world offsets turned back by `unturn`); a morph with no vertex there is all zeros.
fn sparse_targets(out: &mut GltfFile, p: &Prim, r: std::ops::Range<usize>, morphs: &[crate::corrective::Morph], unturn: DAffine3) -> Vec<Value> {
    let to_local = p.to_world.inverse();
    let mut targets = Vec::new();
    for m in morphs {
        let mut idx = Vec::new();
        let mut vals = Vec::new();
        let (mut lo, mut hi) = ([0f32; 3], [0f32; 3]);
        for (k, &vi) in m.indices.iter().enumerate() {
            let vi = vi as usize;
            if !r.contains(&vi) {
                continue;
            }
            let d = to_local * unturn.transform_vector3(m.offsets[k].as_dvec3());
            let d = d.as_vec3();
            idx.push((vi - r.start) as u32);
            vals.extend(d.to_array());
            for q in 0..3 {
                lo[q] = lo[q].min(d[q]);
                hi[q] = hi[q].max(d[q]);
            }
        }
        let count = p.world.len();
        let mut acc = json!({"componentType": FLOAT, "count": count, "type": "VEC3", "min": lo, "max": hi});
        if !idx.is_empty() {
            let iv = push_view(&mut out.json, &mut out.bin, &idx.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(), None);
            let vv = push_view(&mut out.json, &mut out.bin, &f32_bytes(&vals), None);
            acc["sparse"] = json!({"count": idx.len(), "indices": {"bufferView": iv, "componentType": 5125}, "values": {"bufferView": vv}});
        }
        let accs = out.json["accessors"].as_array_mut().unwrap();
        accs.push(acc);
        targets.push(json!({"POSITION": accs.len() - 1}));
    }
    targets
}

/// Mesh `mi`'s `extras.targetNames` (its `old` targets keep their names or get `target_<k>`) with
/// `names` appended, and its default `weights` padded with zeros.
fn name_targets(out: &mut GltfFile, mi: usize, old: usize, names: &[String]) {
    let mesh = &mut out.json["meshes"][mi];
    let mut tn: Vec<Value> = mesh["extras"]["targetNames"].as_array().cloned().unwrap_or_else(|| (0..old).map(|k| json!(format!("target_{k}"))).collect());
    tn.truncate(old);
    tn.extend(names.iter().map(|n| json!(n)));
    if !mesh["extras"].is_object() {
        mesh["extras"] = json!({});
    }
    mesh["extras"]["targetNames"] = json!(tn);
    let mut w: Vec<Value> = mesh["weights"].as_array().cloned().unwrap_or_else(|| vec![json!(0.0); old]);
    w.resize(old + names.len(), json!(0.0));
    mesh["weights"] = json!(w);
}

/// Primitives of mesh `mi` that have no skin were not given the targets: they get zero targets up to
/// `total`.
fn pad_unskinned_prims(out: &mut GltfFile, mi: usize, total: usize) {
    let prim_count = out.json["meshes"][mi]["primitives"].as_array().map_or(0, Vec::len);
    for pi in 0..prim_count {
        let has = out.json["meshes"][mi]["primitives"][pi]["targets"].as_array().map_or(0, Vec::len);
        if has < total {
            let pos = out.json["meshes"][mi]["primitives"][pi]["attributes"]["POSITION"].as_u64().unwrap_or(0) as usize;
            let count = out.json["accessors"][pos]["count"].as_u64().unwrap_or(0);
            let mut all = out.json["meshes"][mi]["primitives"][pi]["targets"].as_array().cloned().unwrap_or_default();
            for _ in has..total {
                let accs = out.json["accessors"].as_array_mut().unwrap();
                accs.push(json!({"componentType": FLOAT, "count": count, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [0.0, 0.0, 0.0]}));
                all.push(json!({"POSITION": accs.len() - 1}));
            }
            out.json["meshes"][mi]["primitives"][pi]["targets"] = json!(all);
        }
    }
}

/// Existing `weights` channels of nodes showing mesh `mi` (`old` targets per key) get zeros for the
/// `added` targets.
fn pad_weight_channels(out: &mut GltfFile, mi: usize, old: usize, added: usize) {
    let nodes: Vec<usize> =
        out.json["nodes"].as_array().map(|a| (0..a.len()).filter(|&i| a[i]["mesh"].as_u64() == Some(mi as u64)).collect()).unwrap_or_default();
    let anims = out.json["animations"].as_array().map_or(0, Vec::len);
    for ai in 0..anims {
        let chans = out.json["animations"][ai]["channels"].as_array().cloned().unwrap_or_default();
        for ch in chans {
            if ch["target"]["path"] != "weights" || !ch["target"]["node"].as_u64().is_some_and(|x| nodes.contains(&(x as usize))) {
                continue;
            }
            let si = ch["sampler"].as_u64().unwrap_or(0) as usize;
            let acc = out.json["animations"][ai]["samplers"][si]["output"].as_u64().unwrap_or(0) as usize;
            let vals = read_floats(out, acc, 1);
            if old == 0 {
                continue;
            }
            let keys = vals.len() / old;
            let mut new = Vec::with_capacity(keys * (old + added));
            for k in 0..keys {
                new.extend_from_slice(&vals[k * old..(k + 1) * old]);
                new.extend(std::iter::repeat_n(0.0f32, added));
            }
            let v = push_view(&mut out.json, &mut out.bin, &f32_bytes(&new), None);
            let a2 = push_accessor(&mut out.json, v, FLOAT as u32, new.len(), "SCALAR", None);
            out.json["animations"][ai]["samplers"][si]["output"] = json!(a2);
        }
    }
}

/// A bound character as spinerig's own asset sees it: the vertebral chain as a [`Skeleton`] (placed
/// where the file has it) and every skinned vertex at rest, each weight moved onto the chain node the
/// bone hangs from (bones off the chain keep fixed rotations relative to it, so for the chain's
/// motion this skinning deforms the mesh exactly as the file's own).
#[derive(Clone, Debug)]
pub struct BoundCharacter {
    /// The chain: `sacrum`, the joints bottom to top, `head`.
    pub skeleton: Skeleton,
    /// Every skinned primitive merged, world space, weights on the chain's nodes.
    pub mesh: TorsoMesh,
    /// Per vertex, the share of its weight on the chain's own nodes (what followed the spine bones
    /// before binding), 0..=1.
    pub chain_share: Vec<f64>,
}

/// Reads the chain and the mesh of a character bound with [`bind_file`]. Errors name the first chain
/// node missing or out of place and say to bind the character first.
pub fn read_bound(doc: &GltfFile, rig: &Rig) -> Result<BoundCharacter> {
    let src = doc.source.as_str();
    let (skeleton, chain) = bound_chain(doc, rig)?;
    let prims = read_prims(doc, &doc.tree.world_rest())?;
    let (mesh, chain_share) = chain_mesh(doc, &prims, &chain);
    if mesh.positions.is_empty() {
        return Err(bad(src, "meshes", "has no skinned primitive; bind the character with spinerig bind"));
    }
    Ok(BoundCharacter { skeleton, mesh, chain_share })
}

/// The vertebral chain of a bound file as a [`Skeleton`] (root at the sacrum's world rest transform,
/// offsets from the nodes) and its nodes, sacrum first. Errors name the first node out of place.
fn bound_chain(doc: &GltfFile, rig: &Rig) -> Result<(Skeleton, Vec<usize>)> {
    let src = doc.source.as_str();
    let (sacrum, joints) = doc.vertebral_nodes(rig)?;
    let n = rig.joints.len();
    let tree = &doc.tree;
    let world = tree.world_rest();
    let mut chain = vec![sacrum];
    chain.extend(joints.iter().rev());
    let mut skel = Skeleton::from_rig(rig);
    for k in 1..chain.len() {
        if tree.parents[chain[k]] != Some(chain[k - 1]) {
            return Err(bad(
                src,
                "nodes",
                format!(
                    "has `{}` not under `{}`; the vertebral chain must run sacrum → L5_S1 → … → the top joint (bind the character with spinerig bind)",
                    tree.names[chain[k]],
                    tree.names[chain[k - 1]]
                ),
            ));
        }
        skel.offsets[k] = tree.rest[chain[k]].translation;
    }
    let (_, r, t) = world[sacrum].to_scale_rotation_translation();
    skel.root_rotation = r.normalize();
    skel.offsets[0] = t;
    if let Some(h) = tree.children(chain[n]).into_iter().find(|&c| tree.names[c] == "head") {
        skel.offsets[n + 1] = tree.rest[h].translation;
    }
    Ok((skel, chain))
}

/// Every skinned primitive merged (world, rest), each weight moved to the chain node (index into
/// `chain`) its bone hangs from, the four largest kept; and per vertex the share on the chain's own nodes.
fn chain_mesh(doc: &GltfFile, prims: &[Prim], chain: &[usize]) -> (TorsoMesh, Vec<f64>) {
    let tree = &doc.tree;
    let node_of_chain: HashMap<usize, usize> = chain.iter().enumerate().map(|(k, &node)| (node, k)).collect();
    let anchor = |mut i: usize| -> usize {
        for _ in 0..tree.names.len() {
            if let Some(&k) = node_of_chain.get(&i) {
                return k;
            }
            match tree.parents[i] {
                Some(p) => i = p,
                None => return 0,
            }
        }
        0
    };
    let skins = skin_joints(doc);
    let mut mesh = TorsoMesh { positions: vec![], normals: vec![], uvs: vec![], indices: vec![], joints: vec![], weights: vec![] };
    let mut chain_share = Vec::new();
    for p in prims {
        let base = mesh.positions.len() as u32;
        mesh.indices.extend(p.indices.iter().map(|i| i + base));
        for v in 0..p.world.len() {
            mesh.positions.push(p.world[v].as_vec3());
            mesh.normals.push(p.normals[v].as_vec3());
            let mut inf: Vec<(usize, f32)> = Vec::new();
            let (mut on_chain, mut all) = (0.0f64, 0.0f64);
            for s in 0..p.sets.len() {
                for k in 0..4 {
                    let w = p.weights[s][v][k];
                    if w > 0.0 {
                        let node = skins[p.skin][p.joints[s][v][k] as usize];
                        all += f64::from(w);
                        if node_of_chain.contains_key(&node) {
                            on_chain += f64::from(w);
                        }
                        let c = anchor(node);
                        match inf.iter_mut().find(|x| x.0 == c) {
                            Some(x) => x.1 += w,
                            None => inf.push((c, w)),
                        }
                    }
                }
            }
            let (j, w) = top_four(&mut inf);
            mesh.joints.push(j);
            mesh.weights.push(w);
            chain_share.push(if all > 0.0 { on_chain / all } else { 0.0 });
        }
    }
    (mesh, chain_share)
}

/// The four largest influences renormalized (all on node 0 when there are none).
fn top_four(inf: &mut Vec<(usize, f32)>) -> ([u16; 4], [f32; 4]) {
    inf.sort_by(|a, b| b.1.total_cmp(&a.1));
    inf.truncate(4);
    let total: f32 = inf.iter().map(|x| x.1).sum::<f32>().max(1e-12);
    let (mut j, mut w) = ([0u16; 4], [0f32; 4]);
    for (k, &(c, x)) in inf.iter().enumerate() {
        j[k] = c as u16;
        w[k] = x / total;
    }
    if inf.is_empty() {
        w[0] = 1.0;
    }
    (j, w)
}

/// Each skin's joint nodes, as the file lists them.
fn skin_joints(doc: &GltfFile) -> Vec<Vec<usize>> {
    doc.json["skins"]
        .as_array()
        .map(|s| s.iter().map(|x| x["joints"].as_array().map(|j| j.iter().map(|v| v.as_u64().unwrap_or(0) as usize).collect()).unwrap_or_default()).collect())
        .unwrap_or_default()
}

/// Whether the file's meshes carry the corrective morphs of `rig` (`flex_<J>` in `extras.targetNames`).
pub fn has_correctives(doc: &GltfFile, rig: &Rig) -> bool {
    let want = format!("flex_{}", rig.joints[0].name);
    doc.json["meshes"].as_array().is_some_and(|m| m.iter().any(|x| x["extras"]["targetNames"].as_array().is_some_and(|t| t.iter().any(|n| n == &json!(want)))))
}

/// Fits the corrective morphs to a bound character that has none and adds them to its meshes (as
/// [`bind_file`] does); returns how many were added (0 when it already has them).
pub fn add_correctives(doc: &mut GltfFile, rig: &Rig) -> Result<usize> {
    if has_correctives(doc, rig) {
        return Ok(0);
    }
    let bound = read_bound(doc, rig)?;
    let morphs = correctives_for(rig, &bound.skeleton, &bound.mesh, &bound.chain_share);
    let world = doc.tree.world_rest();
    let prims = read_prims(doc, &world)?;
    add_morphs(doc, &prims, &morphs, DAffine3::IDENTITY);
    doc.sync_buffer();
    Ok(morphs.len())
}

/// The bound character as an [`crate::asset::Asset`] (for the USD writer): its chain, its merged mesh
/// skinned on the chain, the static `pose` and `animations`, and the corrective morphs when
/// `correctives` (the file's own, else fitted to the mesh).
pub fn asset_of(
    doc: &GltfFile,
    rig: &Rig,
    pose: &[crate::rig::Angles],
    animations: Vec<crate::asset::Animation>,
    correctives: bool,
) -> Result<crate::asset::Asset> {
    let bound = read_bound(doc, rig)?;
    let morphs = if !correctives {
        Vec::new()
    } else if let Some(m) = file_morphs(doc, rig, &read_prims(doc, &doc.tree.world_rest())?)? {
        m
    } else {
        correctives_for(rig, &bound.skeleton, &bound.mesh, &bound.chain_share)
    };
    Ok(crate::asset::Asset { rig: rig.clone(), skeleton: bound.skeleton, torso: bound.mesh, pose: pose.to_vec(), animations, morphs })
}

/// [`crate::corrective::build`] on a character's chain-skinned mesh, each offset scaled by the share of
/// its vertex that follows the spine (`share`, 0..=1): arms, legs and head, which hang off the chain,
/// keep their shape; only the torso swells.
fn correctives_for(rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh, share: &[f64]) -> Vec<crate::corrective::Morph> {
    let mut morphs = crate::corrective::build(rig, skel, mesh);
    for m in &mut morphs {
        for (k, &v) in m.indices.iter().enumerate() {
            m.offsets[k] *= share.get(v as usize).copied().unwrap_or(0.0) as f32;
        }
        compact(m);
    }
    morphs
}

/// Offsets smaller than this in every coordinate are dropped from a character's morphs, metres: the
/// `.usda` writes a micrometre as its last digit, so a smaller offset would be a zero there.
const MIN_OFFSET: f32 = 1e-6;

/// Drops the offsets of a sparse morph below [`MIN_OFFSET`]; one that swells nowhere keeps a single zero
/// offset (the layout of two shapes per joint stays, as `corrective::build` keeps it for a shape with
/// no support).
fn compact(m: &mut crate::corrective::Morph) {
    let keep: Vec<usize> = (0..m.indices.len()).filter(|&k| m.offsets[k].abs().max_element() >= MIN_OFFSET).collect();
    if keep.is_empty() {
        m.indices = vec![m.indices.first().copied().unwrap_or(0)];
        m.offsets = vec![Vec3::ZERO];
    } else {
        m.indices = keep.iter().map(|&k| m.indices[k]).collect();
        m.offsets = keep.iter().map(|&k| m.offsets[k]).collect();
    }
}

/// The corrective morphs a bound file carries (`flex_<J>`/`ext_<J>` POSITION targets of its skinned
/// primitives, in rig order) as offsets on [`read_bound`]'s merged mesh (world space, metres), or
/// `None` when a mesh lacks one of them.
fn file_morphs(doc: &GltfFile, rig: &Rig, prims: &[Prim]) -> Result<Option<Vec<crate::corrective::Morph>>> {
    let src = doc.source.as_str();
    let g = gltf::Gltf::from_slice(&doc.to_glb()).map_err(|e| bad(src, "(file)", format!("cannot be read back ({e})")))?;
    let buf = |_: gltf::Buffer| Some(doc.bin.as_slice());
    let wanted: Vec<String> = rig.joints.iter().flat_map(|j| [format!("flex_{}", j.name), format!("ext_{}", j.name)]).collect();
    let mut morphs: Vec<crate::corrective::Morph> = wanted.iter().map(|n| crate::corrective::Morph { name: n.clone(), ..Default::default() }).collect();
    let mut base = 0u32;
    for p in prims {
        let names: Vec<&str> = doc.json["meshes"][p.mesh]["extras"]["targetNames"]
            .as_array()
            .map(|a| a.iter().map(|x| x.as_str().unwrap_or_default()).collect())
            .unwrap_or_default();
        let slot: Vec<Option<usize>> = names.iter().map(|n| wanted.iter().position(|w| w == n)).collect();
        if (0..wanted.len()).any(|s| !slot.contains(&Some(s))) {
            return Ok(None);
        }
        let Some(prim) = g.meshes().nth(p.mesh).and_then(|m| m.primitives().nth(p.prim)) else { return Ok(None) };
        for (t, target) in prim.reader(buf).read_morph_targets().enumerate() {
            let (Some(s), Some(pos)) = (slot.get(t).copied().flatten(), target.0) else { continue };
            for (v, d) in pos.enumerate() {
                let d = (p.to_world * DVec3::from(d.map(f64::from))).as_vec3();
                if d != Vec3::ZERO {
                    morphs[s].indices.push(base + v as u32);
                    morphs[s].offsets.push(d);
                }
            }
        }
        base += p.world.len() as u32;
    }
    morphs.iter_mut().for_each(compact);
    Ok(Some(morphs))
}

/// The seams that split a character's spine weights over the placed chain: a plane through each joint
/// node, its normal [`SEAM_LEVEL`] of the way from the chain's direction there to vertical, blended over
/// [`SEAM`] of the shorter neighbouring segment (the lowest joint's over the segment above it alone: the
/// sacrum's slice is the whole pelvis below, and the sacrum node sits a few millimetres under L5_S1, so
/// that seam was hard and folded the lower belly in the roll).
struct CharacterSeams {
    /// Per joint node `1..=n`: (centre, unit normal, half-width of the blend), metres.
    planes: Vec<(DVec3, DVec3, f64)>,
}

impl CharacterSeams {
    /// Seams of the chain at rest `cw` (canonical frame; nodes `0..=n + 1`, `n` joints).
    fn new(cw: &[DAffine3], n: usize) -> CharacterSeams {
        let at = |i: usize| cw[i].translation;
        let planes = (1..=n)
            .map(|i| {
                let (below, c, above) = (at(i - 1), at(i), at(i + 1));
                let along = (above - below).normalize_or(DVec3::Y);
                let normal = along.lerp(DVec3::Y, SEAM_LEVEL).normalize_or(DVec3::Y);
                let segment = if i == 1 { (above - c).length() } else { (c - below).length().min((above - c).length()) };
                (c, normal, 0.5 * SEAM * segment)
            })
            .collect();
        CharacterSeams { planes }
    }

    /// The chain nodes (`0` = `sacrum`) sharing the point `p` (canonical frame, metres), weights summing
    /// to 1: node `k` takes `R_k − R_{k+1}`, `R_k` a smoothstep from 0 to 1 across seam `k`.
    fn split(&self, p: DVec3, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let n = self.planes.len();
        let ramp = |k: usize| match k {
            0 => 1.0,
            k if k > n => 0.0,
            k => {
                let (c, normal, half) = self.planes[k - 1];
                let u = (0.5 + 0.5 * (p - c).dot(normal) / half.max(1e-9)).clamp(0.0, 1.0);
                u * u * (3.0 - 2.0 * u)
            }
        };
        let mut prev = 1.0;
        for k in 0..=n {
            let next = ramp(k + 1);
            if prev - next > 1e-9 {
                out.push((k, prev - next));
            }
            prev = next;
        }
        let total: f64 = out.iter().map(|x| x.1).sum();
        out.iter_mut().for_each(|x| x.1 /= total.max(1e-12));
    }

    /// The character's mesh with its weights on the placed skeleton's nodes: each vertex's spine share
    /// split over the chain, its other weights on their bones' nodes, the four largest kept and
    /// renormalized (the largest takes the rounding).
    fn skin(&self, placed: &bind::Placement, mesh: &TorsoMesh) -> TorsoMesh {
        let mut out = mesh.clone();
        let mut split = Vec::new();
        for i in 0..mesh.positions.len() {
            let (j, w) = (mesh.joints[i], mesh.weights[i]);
            let total = f64::from(w.iter().sum::<f32>().max(1e-12));
            let mut inf: Vec<(usize, f64)> = Vec::with_capacity(8);
            let mut add = |node: usize, x: f64| match inf.iter_mut().find(|e| e.0 == node) {
                Some(e) => e.1 += x,
                None => inf.push((node, x)),
            };
            for k in 0..4 {
                if let Some(node) = placed.bone_nodes[j[k] as usize].filter(|_| w[k] > 0.0) {
                    add(node, f64::from(w[k]) / total);
                }
            }
            if placed.spine_weight[i] > 0.0 {
                self.split(mesh.positions[i].as_dvec3(), &mut split);
                for &(node, x) in &split {
                    add(node, placed.spine_weight[i] * x);
                }
            }
            inf.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            inf.truncate(4);
            let kept: f64 = inf.iter().map(|x| x.1).sum();
            let (mut jj, mut ww) = ([0u16; 4], [0f32; 4]);
            for (k, &(node, x)) in inf.iter().enumerate() {
                jj[k] = node as u16;
                ww[k] = (x / kept) as f32;
            }
            ww[0] = 1.0 - ww[1..].iter().sum::<f32>();
            out.joints[i] = jj;
            out.weights[i] = ww;
        }
        out
    }
}
