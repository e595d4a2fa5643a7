//! A user's glTF character: read with the `gltf` crate, its node tree, its spine chain found from the
//! VRM humanoid map or the usual bone names, and written back as `.glb` with additions (animations),
//! every other part of the document kept as it was (meshes, materials, textures, morph targets, nodes,
//! extensions, animations).

use std::path::Path;

use glam::{DQuat, DVec3};
use serde_json::{Value, json};

use crate::clip::Animation;
use crate::error::{Error, Result};
use crate::retarget::{NodeTree, Retargeted, SpineChain, Trs};
use crate::rig::{Angles, Dof, Rig};
use crate::torso::TorsoMesh;

/// Hips names, most specific first (compared after [`normalize`]).
const HIPS_NAMES: &[&str] = &["hips", "hip", "pelvis", "jbipchips", "defspine", "defhips", "root"];
/// Neck names (the lowest neck bone), compared after [`normalize`].
const NECK_NAMES: &[&str] = &["neck", "neck01", "neck1", "jbipcneck", "defspine004", "defneck"];

/// glTF component types and buffer-view targets.
const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// A glTF document held for editing: the JSON as read and the binary buffer 0 (the GLB's BIN chunk).
/// Which VRM humanoid map a character file carries ([`GltfFile::vrm_map`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VrmMap {
    /// VRM 1.0 (the `VRMC_vrm` extension; the model faces +Z).
    V1,
    /// VRM 0.x (the `VRM` extension; the model faces −Z).
    V0,
}

impl VrmMap {
    /// The glTF extension holding the map: `VRMC_vrm` or `VRM`.
    pub fn extension(self) -> &'static str {
        match self {
            VrmMap::V1 => "VRMC_vrm",
            VrmMap::V0 => "VRM",
        }
    }
}

#[derive(Clone, Debug)]
pub struct GltfFile {
    /// Where it came from (a path or a built-in name), for messages.
    pub source: String,
    /// The document, kept whole.
    pub json: Value,
    /// The bytes of buffer 0.
    pub bin: Vec<u8>,
    /// Its nodes as a tree with rest transforms.
    pub tree: NodeTree,
}

/// How far a bound chain's recorded rest angles and limits (`extras`, degrees) may lie from the rig's before
/// [`GltfFile::vertebral_nodes`] says the file was written with another rig: rounding only.
const REST_TOLERANCE_DEG: f64 = 1e-3;

/// A bone name reduced for matching: the part after the last `:` or `|` (namespaces such as
/// `mixamorig:`), lower case, letters and digits only (`spine_01` → `spine01`, `DEF-spine.004` →
/// `defspine004`).
pub fn normalize(name: &str) -> String {
    let tail = name.rsplit([':', '|']).next().unwrap_or(name);
    tail.chars().filter(|c| c.is_ascii_alphanumeric()).map(|c| c.to_ascii_lowercase()).collect()
}

fn bad(file: &str, field: impl Into<String>, problem: impl Into<String>) -> Error {
    Error::invalid(file, field, problem)
}

fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' | b'\n' | b'\r' => continue,
            _ => return None,
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

fn pad4(bin: &mut Vec<u8>) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
}

impl GltfFile {
    /// Reads a `.glb`, or a `.gltf` whose buffers and images are files beside it or `data:` URIs (they
    /// are gathered into the one binary buffer, so the result writes as a self-contained `.glb`).
    pub fn read(path: &Path) -> Result<GltfFile> {
        let source = path.display().to_string();
        let bytes = crate::io::read_bytes(path, crate::limits::get().model_bytes, "model_bytes", "a glTF character file (.glb or .gltf)")?;
        GltfFile::from_bytes(&bytes, &source, path.parent())
    }

    /// [`GltfFile::read`] from bytes; `dir` resolves relative URIs of a `.gltf`.
    pub fn from_bytes(bytes: &[u8], source: &str, dir: Option<&Path>) -> Result<GltfFile> {
        let not_gltf =
            |why: String| bad(source, "(file)", format!("is not a glTF 2.0 file ({why}); export the character from your tool as glTF binary (.glb)"));
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| not_gltf(e.to_string()))?;
        let is_glb = bytes.starts_with(b"glTF");
        let json_bytes: Vec<u8> =
            if is_glb { gltf::binary::Glb::from_slice(bytes).map_err(|e| not_gltf(e.to_string()))?.json.into_owned() } else { bytes.to_vec() };
        let mut json: Value = serde_json::from_slice(&json_bytes).map_err(|e| not_gltf(e.to_string()))?;
        let mut bin = gltf.blob.clone().unwrap_or_default();
        if !is_glb || json["buffers"].as_array().is_some_and(|b| b.iter().skip(1).any(|x| x.get("uri").is_some())) {
            Self::gather(&mut json, &mut bin, source, dir, is_glb)?;
        }
        let doc = &gltf.document;
        let n = doc.nodes().len();
        let mut names = vec![String::new(); n];
        let mut parents = vec![None; n];
        let mut rest = vec![Trs::at(DVec3::ZERO); n];
        for node in doc.nodes() {
            let i = node.index();
            names[i] = node.name().unwrap_or_default().to_string();
            let (t, r, s) = node.transform().decomposed();
            rest[i] = Trs {
                translation: DVec3::from(t.map(f64::from)),
                rotation: DQuat::from_array(r.map(f64::from)).normalize(),
                scale: DVec3::from(s.map(f64::from)),
            };
            for c in node.children() {
                parents[c.index()] = Some(i);
            }
        }
        Ok(GltfFile { source: source.to_string(), json, bin, tree: NodeTree { names, parents, rest } })
    }

    /// Moves every buffer and image that lives outside the document into buffer 0.
    fn gather(json: &mut Value, bin: &mut Vec<u8>, source: &str, dir: Option<&Path>, is_glb: bool) -> Result<()> {
        let load = |uri: &str, field: String| -> Result<Vec<u8>> {
            if let Some(rest) = uri.strip_prefix("data:") {
                let (_, data) = rest.split_once(";base64,").ok_or_else(|| bad(source, field.clone(), "is a data URI that is not base64"))?;
                return decode_base64(data).ok_or_else(|| bad(source, field, "is a data URI with invalid base64"));
            }
            let decoded = percent_decode(uri);
            let p = dir.unwrap_or(Path::new(".")).join(&decoded);
            crate::io::read_bytes(&p, crate::limits::get().model_bytes, "model_bytes", "a buffer or image file")
        };
        let buffers = json["buffers"].as_array().cloned().unwrap_or_default();
        let mut base = Vec::with_capacity(buffers.len());
        let mut merged = if is_glb { std::mem::take(bin) } else { Vec::new() };
        for (i, b) in buffers.iter().enumerate() {
            if is_glb && i == 0 {
                base.push(0u64);
                continue;
            }
            pad4(&mut merged);
            base.push(merged.len() as u64);
            let uri = b["uri"].as_str().ok_or_else(|| bad(source, format!("buffers[{i}].uri"), "is missing; a .gltf buffer needs a uri"))?;
            merged.extend(load(uri, format!("buffers[{i}].uri"))?);
        }
        if let Some(views) = json["bufferViews"].as_array_mut() {
            for v in views {
                let b = v["buffer"].as_u64().unwrap_or(0) as usize;
                let off = v["byteOffset"].as_u64().unwrap_or(0) + base.get(b).copied().unwrap_or(0);
                v["buffer"] = json!(0);
                v["byteOffset"] = json!(off);
            }
        }
        *bin = merged;
        // Images given by file or data URI go into buffer views of buffer 0.
        let images = json["images"].as_array().cloned().unwrap_or_default();
        for (i, img) in images.iter().enumerate() {
            let Some(uri) = img["uri"].as_str() else {
                continue;
            };
            let data = load(uri, format!("images[{i}].uri"))?;
            let mime = if data.starts_with(&[0x89, b'P', b'N', b'G']) { "image/png" } else { "image/jpeg" };
            let view = push_view(json, bin, &data, None);
            let im = &mut json["images"][i];
            im.as_object_mut().unwrap().remove("uri");
            im["bufferView"] = json!(view);
            im["mimeType"] = json!(mime);
        }
        json["buffers"] = json!([{"byteLength": bin.len()}]);
        Ok(())
    }

    /// Whether a node is a joint of some skin.
    fn is_joint(&self, i: usize) -> bool {
        self.json["skins"]
            .as_array()
            .is_some_and(|skins| skins.iter().any(|s| s["joints"].as_array().is_some_and(|j| j.iter().any(|x| x.as_u64() == Some(i as u64)))))
    }

    /// The node path from `hips` up to `neck` as a chain (spine = the nodes strictly between).
    fn chain_between(&self, hips: usize, neck: usize) -> Option<SpineChain> {
        let mut spine = Vec::new();
        let mut k = self.tree.parents[neck]?;
        while k != hips {
            spine.push(k);
            k = self.tree.parents[k]?;
            if spine.len() > self.tree.names.len() {
                return None;
            }
        }
        spine.reverse();
        (!spine.is_empty()).then_some(SpineChain { hips, spine, neck })
    }

    /// The node named `name` (exactly, else ignoring case).
    pub fn node(&self, name: &str) -> Option<usize> {
        let n = &self.tree.names;
        n.iter().position(|x| x == name).or_else(|| n.iter().position(|x| x.eq_ignore_ascii_case(name)))
    }

    /// Finds the spine chain from the hips to the neck. `explicit` names it instead: the hips and the
    /// neck (the bones between are taken from the hierarchy), or every bone from the hips to the neck.
    /// Otherwise, in order: the `VRMC_vrm` (VRM 1.0) or `VRM` (0.x) humanoid map's hips and neck; a
    /// hips bone (`Hips`, `pelvis`, `DEF-spine`, `root`, … with any `prefix:`) that has a neck bone
    /// (`Neck`, `neck_01`, `neck01`, `DEF-spine.004`, …) below it, joints of a skin first.
    pub fn find_spine(&self, explicit: Option<&[String]>) -> Result<SpineChain> {
        let src = self.source.as_str();
        if let Some(names) = explicit {
            let mut nodes = Vec::new();
            for n in names {
                let i = self.node(n).ok_or_else(|| {
                    let some: Vec<&str> = self.tree.names.iter().filter(|s| !s.is_empty()).take(8).map(String::as_str).collect();
                    bad(
                        src,
                        "spine",
                        format!("names bone `{n}`, which is not a node of the file (nodes include: {}); name the bones as the file does", some.join(", ")),
                    )
                })?;
                nodes.push(i);
            }
            if nodes.len() < 2 {
                return Err(bad(src, "spine", "needs at least the hips and the neck, bottom to top"));
            }
            let chain = if nodes.len() == 2 {
                self.chain_between(nodes[0], nodes[1]).ok_or_else(|| {
                    bad(src, "spine", format!("`{}` is not below `{}` with a bone between them; give the hips first, the neck last", names[1], names[0]))
                })?
            } else {
                SpineChain { hips: nodes[0], spine: nodes[1..nodes.len() - 1].to_vec(), neck: *nodes.last().unwrap() }
            };
            chain.check(&self.tree, src)?;
            return Ok(chain);
        }
        // The VRM humanoid map.
        if let (Some(map), Some(h), Some(n)) = (self.vrm_map(), self.vrm_node("hips"), self.vrm_node("neck")) {
            if let Some(c) = (h < self.tree.names.len() && n < self.tree.names.len()).then(|| self.chain_between(h, n)).flatten() {
                return Ok(c);
            }
            return Err(bad(
                src,
                format!("extensions.{}.humanoid", map.extension()),
                "maps hips and neck to nodes without a spine bone between them; name the spine bones explicitly",
            ));
        }
        let norm: Vec<String> = self.tree.names.iter().map(|s| normalize(s)).collect();
        let found = |list: &[&str]| -> Vec<usize> {
            let mut out = Vec::new();
            for want in list {
                for (i, n) in norm.iter().enumerate() {
                    if n == want && !out.contains(&i) {
                        out.push(i);
                    }
                }
            }
            // Joints of a skin first, the name order otherwise kept.
            out.sort_by_key(|&i| !self.is_joint(i));
            out
        };
        let (hips, necks) = (found(HIPS_NAMES), found(NECK_NAMES));
        for &h in &hips {
            for &n in &necks {
                if let Some(c) = self.chain_between(h, n) {
                    return Ok(c);
                }
            }
        }
        let looked = format!(
            "looked for a VRMC_vrm or VRM humanoid map, then a hips bone ({}) with a neck bone ({}) below it and a spine bone between; found {} hips and {} neck candidates",
            "Hips, pelvis, mixamorig:Hips, DEF-spine, root",
            "Neck, neck_01, neck01, DEF-spine.004",
            hips.len(),
            necks.len()
        );
        Err(bad(src, "spine", format!("has no recognisable spine chain ({looked}); name the bones from the hips to the neck explicitly")))
    }

    /// The VRM humanoid map the file carries, if any: VRM 1.0's (`extensions.VRMC_vrm.humanoid.humanBones`,
    /// bone name → `{node}`), else VRM 0.x's (`extensions.VRM.humanoid.humanBones`, a list of
    /// `{bone, node}`). A VRM file is a binary glTF with one.
    pub fn vrm_map(&self) -> Option<VrmMap> {
        let ext = &self.json["extensions"];
        if ext["VRMC_vrm"]["humanoid"]["humanBones"].is_object() {
            Some(VrmMap::V1)
        } else if ext["VRM"]["humanoid"]["humanBones"].is_array() {
            Some(VrmMap::V0)
        } else {
            None
        }
    }

    /// The node the file's VRM humanoid map gives the human bone `bone` (`hips`, `spine`, `neck`, …: the
    /// names both versions share), if it maps it.
    pub fn vrm_node(&self, bone: &str) -> Option<usize> {
        let ext = &self.json["extensions"];
        let node = match self.vrm_map()? {
            VrmMap::V1 => &ext["VRMC_vrm"]["humanoid"]["humanBones"][bone]["node"],
            VrmMap::V0 => ext["VRM"]["humanoid"]["humanBones"].as_array()?.iter().find(|x| x["bone"] == bone).map(|x| &x["node"])?,
        };
        node.as_u64().map(|x| x as usize)
    }

    /// Whether the file has a skinned mesh (a mesh node with a skin).
    pub fn is_skinned(&self) -> bool {
        self.json["nodes"].as_array().is_some_and(|n| n.iter().any(|x| x.get("mesh").is_some() && x.get("skin").is_some()))
    }

    /// Appends a retargeted clip as a new animation: one LINEAR rotation channel per driven node,
    /// named after the clip (made unique among the file's animations), with `extras.spinerig_retarget`
    /// holding the fps, the vertebral targets per key (degrees) and the grouping.
    pub fn add_retargeted(&mut self, r: &Retargeted, groups: &[(String, Vec<String>)]) {
        let frames = r.frames();
        let times: Vec<f32> = (0..frames).map(|k| (k as f64 / r.fps as f64) as f32).collect();
        let tview = push_view(&mut self.json, &mut self.bin, &f32_bytes(&times), None);
        let tacc = push_accessor(&mut self.json, tview, FLOAT, frames, "SCALAR", Some((vec![times[0] as f64], vec![*times.last().unwrap() as f64])));
        let nn = r.nodes.len();
        let mut channels = Vec::new();
        let mut samplers = Vec::new();
        for (i, &node) in r.nodes.iter().enumerate() {
            let qs: Vec<f32> = (0..frames).flat_map(|k| r.rotations[k * nn + i].to_array()).collect();
            let v = push_view(&mut self.json, &mut self.bin, &f32_bytes(&qs), None);
            let a = push_accessor(&mut self.json, v, FLOAT, frames, "VEC4", None);
            samplers.push(json!({"input": tacc, "output": a, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": i, "target": {"node": node, "path": "rotation"}}));
        }
        let existing: Vec<String> =
            self.json["animations"].as_array().map(|a| a.iter().filter_map(|x| x["name"].as_str().map(String::from)).collect()).unwrap_or_default();
        let mut name = r.name.clone();
        let mut k = 2;
        while existing.contains(&name) {
            name = format!("{}.{k}", r.name);
            k += 1;
        }
        let targets: Vec<[f64; 3]> = r.targets.iter().map(|t| t.to_array()).collect();
        let groups: Vec<Value> = groups.iter().map(|(b, j)| json!({"bone": b, "joints": j})).collect();
        let anim = json!({
            "name": name,
            "channels": channels,
            "samplers": samplers,
            "extras": {"spinerig_retarget": {"fps": r.fps, "order": "YXZ", "targets": targets, "groups": groups}},
        });
        array(&mut self.json, "animations").push(anim);
        self.sync_buffer();
    }

    /// Sets buffer 0's `byteLength` to the binary data held (padded to 4 bytes).
    pub(crate) fn sync_buffer(&mut self) {
        pad4(&mut self.bin);
        let len = self.bin.len();
        let buffers = array(&mut self.json, "buffers");
        if buffers.is_empty() {
            buffers.push(json!({}));
        }
        buffers[0]["byteLength"] = json!(len);
    }

    /// The document as `.glb` bytes (JSON chunk padded with spaces, BIN chunk with zeros).
    pub fn to_glb(&self) -> Vec<u8> {
        let mut j = serde_json::to_vec(&self.json).expect("a JSON value serialises");
        while !j.len().is_multiple_of(4) {
            j.push(b' ');
        }
        let mut b = self.bin.clone();
        pad4(&mut b);
        let has_bin = !b.is_empty();
        let total = 12 + 8 + j.len() + if has_bin { 8 + b.len() } else { 0 };
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(j.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&j);
        if has_bin {
            out.extend_from_slice(&(b.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&b);
        }
        out
    }

    /// Writes the document as a `.glb`, whole or not at all.
    pub fn write_glb(&self, path: &Path) -> Result<()> {
        let bytes = self.to_glb();
        crate::io::write_atomic(path, |w| w.write_all(&bytes).map_err(crate::io::write_error(path)))
    }

    /// A new document holding `tree` as nodes (one scene of its roots), optionally with a named skinned
    /// mesh whose joint indices are node indices of `tree` (every node is a joint of its skin).
    pub fn from_tree(tree: &NodeTree, mesh: Option<(&str, &TorsoMesh)>, source: &str) -> GltfFile {
        let mut json = json!({"asset": {"version": "2.0", "generator": crate::export::gltf::GENERATOR}, "scene": 0});
        let mut bin = Vec::new();
        let nodes: Vec<Value> = (0..tree.names.len())
            .map(|i| {
                let r = &tree.rest[i];
                let mut n = json!({"name": tree.names[i]});
                let kids = tree.children(i);
                if !kids.is_empty() {
                    n["children"] = json!(kids);
                }
                if r.translation != DVec3::ZERO {
                    n["translation"] = json!(r.translation.as_vec3().to_array());
                }
                if r.rotation != DQuat::IDENTITY {
                    n["rotation"] = json!(r.rotation.as_quat().to_array());
                }
                n
            })
            .collect();
        json["nodes"] = Value::Array(nodes);
        let mut roots: Vec<usize> = (0..tree.names.len()).filter(|&i| tree.parents[i].is_none()).collect();
        if let Some((mesh_name, m)) = mesh {
            let world = tree.world_rest();
            let joints: Vec<usize> = (0..tree.names.len()).collect();
            let ibm: Vec<f32> = joints.iter().flat_map(|&j| glam::DMat4::from(world[j].inverse()).as_mat4().to_cols_array()).collect();
            let v = push_view(&mut json, &mut bin, &f32_bytes(&ibm), None);
            let ibm_acc = push_accessor(&mut json, v, FLOAT, joints.len(), "MAT4", None);
            let pos: Vec<f32> = m.positions.iter().flat_map(|p| p.to_array()).collect();
            let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
            for p in &m.positions {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k] as f64);
                    hi[k] = hi[k].max(p[k] as f64);
                }
            }
            let v = push_view(&mut json, &mut bin, &f32_bytes(&pos), Some(ARRAY_BUFFER));
            let pa = push_accessor(&mut json, v, FLOAT, m.positions.len(), "VEC3", Some((lo.to_vec(), hi.to_vec())));
            let nor: Vec<f32> = m.normals.iter().flat_map(|p| p.normalize_or_zero().to_array()).collect();
            let v = push_view(&mut json, &mut bin, &f32_bytes(&nor), Some(ARRAY_BUFFER));
            let na = push_accessor(&mut json, v, FLOAT, m.normals.len(), "VEC3", None);
            let jb: Vec<u8> = m.joints.iter().flat_map(|j| j.iter().flat_map(|x| x.to_le_bytes())).collect();
            let v = push_view(&mut json, &mut bin, &jb, Some(ARRAY_BUFFER));
            let ja = push_accessor(&mut json, v, UNSIGNED_SHORT, m.joints.len(), "VEC4", None);
            let wf: Vec<f32> = m.weights.iter().flat_map(|w| w.to_vec()).collect();
            let v = push_view(&mut json, &mut bin, &f32_bytes(&wf), Some(ARRAY_BUFFER));
            let wa = push_accessor(&mut json, v, FLOAT, m.weights.len(), "VEC4", None);
            let ib: Vec<u8> = m.indices.iter().flat_map(|x| x.to_le_bytes()).collect();
            let v = push_view(&mut json, &mut bin, &ib, Some(ELEMENT_ARRAY_BUFFER));
            let ia = push_accessor(&mut json, v, UNSIGNED_INT, m.indices.len(), "SCALAR", None);
            json["meshes"] =
                json!([{"name": mesh_name, "primitives": [{"attributes": {"POSITION": pa, "NORMAL": na, "JOINTS_0": ja, "WEIGHTS_0": wa}, "indices": ia}]}]);
            json["skins"] = json!([{"name": "skeleton", "joints": joints, "inverseBindMatrices": ibm_acc, "skeleton": roots[0]}]);
            let mesh_node = tree.names.len();
            array(&mut json, "nodes").push(json!({"name": mesh_name, "mesh": 0, "skin": 0}));
            roots.push(mesh_node);
        }
        json["scenes"] = json!([{"nodes": roots}]);
        let mut c = GltfFile { source: source.to_string(), json, bin, tree: tree.clone() };
        c.sync_buffer();
        c
    }
}

impl GltfFile {
    /// The nodes of the vertebral chain in a bound character: `sacrum`, then the rig's joints in rig
    /// order (top to bottom). Errors name the first missing node and say how to make one, or the first
    /// joint whose recorded rest angles and limits (`extras`) are another rig's and which rig to give.
    pub fn vertebral_nodes(&self, rig: &Rig) -> Result<(usize, Vec<usize>)> {
        let find = |name: &str| self.tree.names.iter().position(|n| n == name);
        let missing = |name: &str| {
            bad(
                &self.source,
                "nodes",
                format!(
                    "has no node `{name}` of rig `{}`'s vertebral chain; bind the character first (spinerig's bind writes the chain into it) and give the same rig",
                    rig.name
                ),
            )
        };
        let sacrum = find("sacrum").ok_or_else(|| missing("sacrum"))?;
        let joints = rig.joints.iter().map(|j| find(&j.name).ok_or_else(|| missing(&j.name))).collect::<Result<Vec<_>>>()?;
        // A chain written for another rig carries that rig's rest angles and limits: this rig's clips
        // would bend it by other ranges than its correctives were fitted to.
        for (j, &node) in rig.joints.iter().zip(&joints) {
            let extras = &self.json["nodes"][node]["extras"];
            let dofs = ["flexion", "axial", "lateral"];
            let file: Option<Vec<f64>> =
                dofs.iter().flat_map(|k| [extras["rest"][*k].as_f64(), extras["limits"][*k][0].as_f64(), extras["limits"][*k][1].as_f64()]).collect();
            let Some(file) = file else { continue };
            let want: Vec<f64> = [Dof::Flexion, Dof::Axial, Dof::Lateral].iter().flat_map(|&d| [j.rest[d], j.limits[d][0], j.limits[d][1]]).collect();
            let off = file.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if off > REST_TOLERANCE_DEG {
                let scene = self.json["scene"].as_u64().unwrap_or(0) as usize;
                let bound = self.json["scenes"][scene]["extras"]["spinerig_bind"]["rig"].as_str().map(|r| format!("`{r}`, ")).unwrap_or_default();
                return Err(bad(
                    &self.source,
                    "nodes",
                    format!(
                        "has `{}` with another rig's rest angles and limits (extras, up to {off:.3}° from rig `{}`'s): it was written with another rig; give that one ({bound}--rig NAME|FILE)",
                        j.name, rig.name
                    ),
                ));
            }
        }
        Ok((sacrum, joints))
    }

    /// Poses a bound character: the chain's joint nodes get the local rotations of `pose` (degrees,
    /// rig order); nothing else changes.
    pub fn set_pose(&mut self, rig: &Rig, pose: &[Angles]) -> Result<()> {
        let (_, joints) = self.vertebral_nodes(rig)?;
        for (j, &node) in joints.iter().enumerate() {
            let q = crate::pose::joint_rotation(pose[j]).as_quat().normalize();
            self.json["nodes"][node]["rotation"] = json!(q.to_array());
            self.tree.rest[node].rotation = q.as_dquat();
        }
        // The scene records the pose's sums (as spinerig's own files do), merged into its extras.
        let scene = self.json["scene"].as_u64().unwrap_or(0) as usize;
        if let Some(sc) = self.json["scenes"].get_mut(scene) {
            if !sc["extras"].is_object() {
                sc["extras"] = json!({});
            }
            sc["extras"]["rig"] = json!(rig.name);
            sc["extras"]["sums"] = json!(crate::rig::sums(pose));
        }
        Ok(())
    }

    /// Sets the default weights of the corrective morphs (`flex_<J>`/`ext_<J>`) of every mesh that has
    /// them to those of `pose` (degrees, rig order); other morph weights are kept.
    pub fn set_morph_weights(&mut self, rig: &Rig, pose: &[Angles]) {
        let w = crate::corrective::weights(rig, pose);
        let wanted: Vec<String> = rig.joints.iter().flat_map(|j| [format!("flex_{}", j.name), format!("ext_{}", j.name)]).collect();
        let Some(meshes) = self.json["meshes"].as_array_mut() else { return };
        for mesh in meshes {
            let names: Vec<String> =
                mesh["extras"]["targetNames"].as_array().map(|a| a.iter().map(|x| x.as_str().unwrap_or_default().to_string()).collect()).unwrap_or_default();
            if !names.iter().any(|n| wanted.contains(n)) {
                continue;
            }
            let mut weights: Vec<Value> = mesh["weights"].as_array().cloned().unwrap_or_default();
            weights.resize(names.len(), json!(0.0));
            for (t, n) in names.iter().enumerate() {
                if let Some(s) = wanted.iter().position(|x| x == n) {
                    weights[t] = json!(w[s]);
                }
            }
            mesh["weights"] = json!(weights);
        }
    }

    /// Adds a baked vertebral clip to a bound character: one LINEAR rotation channel per joint node,
    /// `extras.spinerig` as in every spinerig animation (fps, order, targets), and, on every mesh node
    /// whose mesh has the corrective morphs (`flex_<J>`/`ext_<J>` in `extras.targetNames`) and when
    /// `correctives`, a `weights` channel driving them (a `breath` target follows the clip's breathing
    /// weight; the mesh's other morph targets keep their default weights).
    pub fn add_vertebral(&mut self, rig: &Rig, anim: &Animation, correctives: bool) -> Result<()> {
        let (_, joints) = self.vertebral_nodes(rig)?;
        let frames = anim.frames();
        let times: Vec<f32> = (0..frames).map(|k| (k as f64 / anim.fps as f64) as f32).collect();
        let tview = push_view(&mut self.json, &mut self.bin, &f32_bytes(&times), None);
        let tacc = push_accessor(&mut self.json, tview, FLOAT, frames, "SCALAR", Some((vec![times[0] as f64], vec![*times.last().unwrap() as f64])));
        let mut channels = Vec::new();
        let mut samplers = Vec::new();
        for (j, &node) in joints.iter().enumerate() {
            let mut prev: Option<glam::Quat> = None;
            let mut qs = Vec::with_capacity(frames * 4);
            for k in 0..frames {
                let mut q = anim.frame(k)[j];
                if prev.is_some_and(|p| p.dot(q) < 0.0) {
                    q = -q;
                }
                prev = Some(q);
                qs.extend(q.to_array());
            }
            let v = push_view(&mut self.json, &mut self.bin, &f32_bytes(&qs), None);
            let a = push_accessor(&mut self.json, v, FLOAT, frames, "VEC4", None);
            channels.push(json!({"sampler": samplers.len(), "target": {"node": node, "path": "rotation"}}));
            samplers.push(json!({"input": tacc, "output": a, "interpolation": "LINEAR"}));
        }
        // Corrective morph weights.
        let wanted: Vec<String> = rig.joints.iter().flat_map(|j| [format!("flex_{}", j.name), format!("ext_{}", j.name)]).collect();
        let nodes = self.json["nodes"].as_array().cloned().unwrap_or_default();
        for (ni, node) in nodes.iter().enumerate() {
            let Some(mi) = node["mesh"].as_u64().map(|x| x as usize) else {
                continue;
            };
            let mesh = &self.json["meshes"][mi];
            let names: Vec<String> =
                mesh["extras"]["targetNames"].as_array().map(|a| a.iter().map(|x| x.as_str().unwrap_or_default().to_string()).collect()).unwrap_or_default();
            let slot: Vec<Option<usize>> = names.iter().map(|n| wanted.iter().position(|w| w == n).filter(|_| correctives)).collect();
            // The breathing shape (`breath`) follows the clip's breathing weight when it has one.
            let breath = names.iter().position(|n| n == crate::breath::NAME).filter(|_| anim.breath.len() == frames);
            if slot.iter().all(Option::is_none) && breath.is_none() {
                continue;
            }
            let defaults: Vec<f32> = (0..names.len()).map(|t| mesh["weights"][t].as_f64().unwrap_or(0.0) as f32).collect();
            let mut out = Vec::with_capacity(frames * names.len());
            for k in 0..frames {
                let w = crate::corrective::weights_of_rotations(rig, anim.frame(k));
                for (t, s) in slot.iter().enumerate() {
                    out.push(if breath == Some(t) { anim.breath[k] } else { s.map_or(defaults[t], |s| w[s]) });
                }
            }
            let v = push_view(&mut self.json, &mut self.bin, &f32_bytes(&out), None);
            let a = push_accessor(&mut self.json, v, FLOAT, frames * names.len(), "SCALAR", None);
            channels.push(json!({"sampler": samplers.len(), "target": {"node": ni, "path": "weights"}}));
            samplers.push(json!({"input": tacc, "output": a, "interpolation": "LINEAR"}));
        }
        let existing: Vec<String> =
            self.json["animations"].as_array().map(|a| a.iter().filter_map(|x| x["name"].as_str().map(String::from)).collect()).unwrap_or_default();
        let mut name = anim.name.clone();
        let mut k = 2;
        while existing.contains(&name) {
            name = format!("{}.{k}", anim.name);
            k += 1;
        }
        let targets: Vec<[f64; 3]> = anim.targets.iter().map(|t| t.to_array()).collect();
        array(&mut self.json, "animations").push(json!({
            "name": name, "channels": channels, "samplers": samplers,
            "extras": {"spinerig": {"fps": anim.fps, "order": "YXZ", "targets": targets}},
        }));
        self.sync_buffer();
        Ok(())
    }
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = (b[i] == b'%' && i + 2 < b.len()).then(|| std::str::from_utf8(&b[i + 1..i + 3]).ok().and_then(|h| u8::from_str_radix(h, 16).ok())).flatten();
        if let Some(v) = hex {
            out.push(v);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The array at `json[key]`, created when missing.
fn array<'a>(json: &'a mut Value, key: &str) -> &'a mut Vec<Value> {
    if !json[key].is_array() {
        json[key] = json!([]);
    }
    json[key].as_array_mut().unwrap()
}

/// Appends `bytes` to buffer 0 (4-byte aligned) as a new buffer view; returns its index.
pub(crate) fn push_view(json: &mut Value, bin: &mut Vec<u8>, bytes: &[u8], target: Option<u32>) -> usize {
    pad4(bin);
    let off = bin.len();
    bin.extend_from_slice(bytes);
    let mut v = json!({"buffer": 0, "byteOffset": off, "byteLength": bytes.len()});
    if let Some(t) = target {
        v["target"] = json!(t);
    }
    let views = array(json, "bufferViews");
    views.push(v);
    views.len() - 1
}

/// Appends an accessor over a whole buffer view; returns its index.
pub(crate) fn push_accessor(json: &mut Value, view: usize, component: u32, count: usize, kind: &str, bounds: Option<(Vec<f64>, Vec<f64>)>) -> usize {
    let mut a = json!({"bufferView": view, "componentType": component, "count": count, "type": kind});
    if let Some((lo, hi)) = bounds {
        a["min"] = json!(lo.iter().map(|&x| x as f32).collect::<Vec<_>>());
        a["max"] = json!(hi.iter().map(|&x| x as f32).collect::<Vec<_>>());
    }
    let acc = array(json, "accessors");
    acc.push(a);
    acc.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_normalise_across_conventions() {
        assert_eq!(normalize("mixamorig:Spine1"), "spine1");
        assert_eq!(normalize("spine_01"), "spine01");
        assert_eq!(normalize("DEF-spine.004"), "defspine004");
        assert_eq!(normalize("Armature|Hips"), "hips");
    }

    #[test]
    fn vrm_maps_of_both_versions_give_the_chain() {
        let rig = crate::Rig::default_rig();
        let (tree, chain) = crate::retarget::Preset::Vrm.skeleton(&rig).unwrap();
        let mut doc = GltfFile::from_tree(&tree, None, "vrm");
        assert_eq!((doc.vrm_map(), doc.vrm_node("hips")), (None, None));
        // Node names nothing could guess: only the map tells the chain.
        for node in doc.json["nodes"].as_array_mut().unwrap() {
            node["name"] = serde_json::json!("bone");
        }
        doc.tree.names.iter_mut().for_each(|n| *n = "bone".into());
        let bones = [("hips", chain.hips), ("spine", chain.spine[0]), ("neck", chain.neck)];
        let v0: Vec<serde_json::Value> = bones.iter().map(|(b, n)| serde_json::json!({"bone": b, "node": n})).collect();
        doc.json["extensions"] = serde_json::json!({"VRM": {"humanoid": {"humanBones": v0}}});
        assert_eq!((doc.vrm_map(), doc.vrm_node("neck"), doc.vrm_node("chest")), (Some(VrmMap::V0), Some(chain.neck), None));
        assert_eq!(doc.find_spine(None).unwrap(), chain);
        // VRM 1.0 first when a file carries both.
        let v1: serde_json::Map<String, serde_json::Value> = bones.iter().map(|(b, n)| (b.to_string(), serde_json::json!({"node": n}))).collect();
        doc.json["extensions"]["VRMC_vrm"] = serde_json::json!({"specVersion": "1.0", "humanoid": {"humanBones": v1}});
        assert_eq!((doc.vrm_map(), doc.vrm_node("spine")), (Some(VrmMap::V1), Some(chain.spine[0])));
        assert_eq!(doc.find_spine(None).unwrap(), chain);
    }

    #[test]
    fn base64_decodes() {
        assert_eq!(decode_base64("aGVsbG8=").unwrap(), b"hello");
        assert!(decode_base64("a*b").is_none());
    }
}
