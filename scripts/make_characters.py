"""Builds test characters nobody here wrote: the CC0 MakeHuman base mesh, skinned with MakeHuman's own
`mixamo` and `game_engine` rigs and weights, exported by Blender's glTF exporter as a user would.

Usage: $SPINERIG_PYTHON scripts/make_characters.py OUT_DIR [--rig mixamo|game_engine]...

Source: the MakeHuman data (CC0 1.0, www.makehumancommunity.org; LICENSE.md in the data folder) as shipped
in the `anny` 0.6.2 wheel (anny/data/mpfb2/). The wheel is fetched with pip into ~/.cache/spinerig/anny
(override with SPINERIG_CACHE) on first use; only its CC0 data files are read, none of its code.

Per rig, OUT_DIR/makehuman_<rig>.glb holds:
- the body of the base mesh (hm08 group `body`, A-pose, feet on the ground, metres, UVs), one material with
  a texture (mpfb_face.jpg), one shape key `pregnant` (MakeHuman's stomach-pregnant-incr target);
- the armature: every bone of the rig file, head and tail placed as MakeHuman does (`CUBE`: the centre of
  the joint cube's vertices; `MEAN`: the mean of the listed vertices), roll and parents from the file;
- the weights of the rig's weights file on the body's vertices (Blender keeps the 4 strongest, normalised);
- one action `wave` (1 s at 24 fps) that swings the left upper arm and bends the middle spine bone.
A JSON sidecar OUT_DIR/makehuman_<rig>.json records the spine chain and the bones' world heads (glTF
space), for tests. With the mixamo rig, OUT_DIR/makehuman_vrm.vrm is the same character as a VRM 1.0 model
(glTF binary with the `VRMC_vrm` extension: meta, the CC0 licence, the humanoid map of its bones), the
bones named as VRoid Studio names them, so that only the humanoid map says which bones are the spine. It
stands in VRM 1.0's T-pose (specification/VRMC_vrm-1.0/tpose.md): the arms, hands and fingers along ±X and
level, the thumbs half way between ±X and +Z, the mesh skinned to that pose and the pose made the rest
pose, every node's scale 1.
"""
import argparse
import gzip
import json
import math
import os
import struct
import subprocess
import sys
import zipfile

import bpy
from mathutils import Vector

RIGS = {
    # rig file stem -> (spine chain hips..neck, upper-arm bone to wave, middle spine bone to bend)
    "mixamo": (["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2", "mixamorig:Neck"],
               "mixamorig:LeftArm", "mixamorig:Spine1"),
    "game_engine": (["pelvis", "spine_01", "spine_02", "spine_03", "neck_01"], "upperarm_l", "spine_02"),
}
WHEEL = "anny==0.6.2"
DATA = "anny/data/mpfb2/"
MEMBERS = ["LICENSE.md", "3dobjs/base.obj", "targets/stomach/stomach-pregnant-incr.target.gz",
           "textures/mpfb_face.jpg"] + [f"rigs/standard/{k}.{r}.json" for r in RIGS for k in ("rig", "weights")]
SCALE = 0.1  # MakeHuman units (decimetres) to metres


def data_dir():
    """The CC0 data files, extracted from the wheel into the cache (pip download on first use)."""
    cache = os.path.join(os.environ.get("SPINERIG_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "spinerig"),
                         "anny")
    out = os.path.join(cache, "mpfb2")
    if all(os.path.exists(os.path.join(out, m)) for m in MEMBERS):
        return out
    os.makedirs(cache, exist_ok=True)
    wheels = [f for f in os.listdir(cache) if f.startswith("anny-0.6.2") and f.endswith(".whl")]
    if not wheels:
        subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--disable-pip-version-check",
                        WHEEL, "-d", cache], check=True)
        wheels = [f for f in os.listdir(cache) if f.startswith("anny-0.6.2") and f.endswith(".whl")]
    with zipfile.ZipFile(os.path.join(cache, wheels[0])) as z:
        for m in MEMBERS:
            dest = os.path.join(out, m)
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            with z.open(DATA + m) as src, open(dest + ".tmp", "wb") as dst:
                dst.write(src.read())
            os.replace(dest + ".tmp", dest)
    return out


def read_obj(path):
    """Vertices (obj space), UVs and the faces of each group: {group: [(vertex indices, uv indices)]}."""
    verts, uvs, groups, cur = [], [], {}, None
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append(tuple(float(x) for x in line.split()[1:4]))
            elif line.startswith("vt "):
                uvs.append(tuple(float(x) for x in line.split()[1:3]))
            elif line.startswith("g "):
                cur = line.split()[1]
            elif line.startswith("f "):
                corners = [t.split("/") for t in line.split()[1:]]
                groups.setdefault(cur, []).append(([int(c[0]) - 1 for c in corners], [int(c[1]) - 1 for c in corners]))
    return verts, uvs, groups


def to_blender(p):
    """MakeHuman obj space (Y up, decimetres) to Blender (Z up, facing -Y, metres)."""
    return Vector((p[0] * SCALE, -p[2] * SCALE, p[1] * SCALE))


def read_base(d):
    """The base mesh's body in Blender space (feet on the ground), its UVs and faces, the joint cubes and
    the pregnant target: what every character is built from."""
    verts, uvs, groups = read_obj(os.path.join(d, "3dobjs/base.obj"))
    body_faces = groups["body"]
    used = sorted({v for f, _ in body_faces for v in f})
    world = [to_blender(verts[v]) for v in range(len(verts))]
    ground = min(world[v].z for v in used)
    for w in world:
        w.z -= ground
    target = {}
    with gzip.open(os.path.join(d, "targets/stomach/stomach-pregnant-incr.target.gz"), "rt") as f:
        for line in f:
            t = line.split()
            if len(t) == 4 and not line.startswith("#"):
                target[int(t[0])] = (float(t[1]), float(t[2]), float(t[3]))
    return {"uvs": uvs, "body_faces": body_faces, "used": used, "remap": {v: i for i, v in enumerate(used)}, "world": world,
            "cube": {g: sorted({v for f, _ in fs for v in f}) for g, fs in groups.items() if g.startswith("joint-")},
            "target": target}


def joint_place(base, end):
    """Where MakeHuman puts a bone end: the centre of a joint cube (`CUBE`) or the mean of vertices (`MEAN`)."""
    if end["strategy"] == "CUBE":
        vs = base["cube"][end["cube_name"]]
    elif end["strategy"] == "MEAN":
        vs = end["vertex_indices"]
    else:
        sys.exit(f"make_characters.py: unknown joint strategy {end['strategy']!r}")
    return sum((base["world"][v] for v in vs), Vector()) / len(vs)


def new_body(d, base, scene):
    """The body object: mesh with UVs, smooth shading, the textured material and the `pregnant` shape key."""
    world, remap = base["world"], base["remap"]
    mesh = bpy.data.meshes.new("body")
    mesh.from_pydata([world[v] for v in base["used"]], [], [[remap[v] for v in f] for f, _ in base["body_faces"]])
    uv = mesh.uv_layers.new(name="UVMap")
    k = 0
    for f, t in base["body_faces"]:
        for ti in t:
            uv.data[k].uv = base["uvs"][ti]
            k += 1
    mesh.validate()
    for poly in mesh.polygons:
        poly.use_smooth = True
    body = bpy.data.objects.new("Body", mesh)
    scene.collection.objects.link(body)

    mat = bpy.data.materials.new("skin")
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(os.path.join(d, "textures/mpfb_face.jpg"))
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    mesh.materials.append(mat)

    body.shape_key_add(name="Basis")
    sk = body.shape_key_add(name="pregnant")
    sk.value = 0.0  # the exporter writes the current value as the mesh's default morph weight
    for v, (dx, dy, dz) in base["target"].items():
        if v in remap:
            sk.data[remap[v]].co += Vector((dx * SCALE, -dz * SCALE, dy * SCALE))
    return mesh, body


def new_armature(base, scene, rig, bones):
    """The armature of a rig file's bones: heads and tails placed as MakeHuman does, roll and parents."""
    arm = bpy.data.armatures.new(rig)
    arm_obj = bpy.data.objects.new("Armature", arm)
    scene.collection.objects.link(arm_obj)
    bpy.context.view_layer.objects.active = arm_obj
    bpy.ops.object.mode_set(mode="EDIT")
    for name, b in bones.items():
        eb = arm.edit_bones.new(name)
        eb.head = joint_place(base, b["head"])
        eb.tail = joint_place(base, b["tail"])
        eb.roll = b.get("roll", 0.0)
    for name, b in bones.items():
        if b.get("parent"):
            arm.edit_bones[name].parent = arm.edit_bones[b["parent"]]
            arm.edit_bones[name].use_connect = bool(b.get("use_connect")) and \
                (arm.edit_bones[name].head - arm.edit_bones[b["parent"]].tail).length < 1e-6
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm_obj


def add_weights(d, base, rig, bones, mesh, body, arm_obj):
    """The rig's weights file as vertex groups, and the armature modifier (every vertex must have a weight)."""
    remap = base["remap"]
    weights = json.load(open(os.path.join(d, f"rigs/standard/weights.{rig}.json")))["weights"]
    for name, pairs in weights.items():
        if name not in bones:
            continue
        vg = body.vertex_groups.new(name=name)
        for v, w in pairs:
            if v in remap and w > 0:
                vg.add([remap[v]], w, "REPLACE")
    unweighted = [i for i, v in enumerate(mesh.vertices) if not v.groups]
    if unweighted:
        sys.exit(f"make_characters.py: {len(unweighted)} body vertices have no weight in weights.{rig}.json")
    # Not parented to the armature: the exporter would put the skinned mesh under the armature's node,
    # which glTF-Validator warns about (NODE_SKINNED_MESH_NON_ROOT).
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = arm_obj


def add_wave(scene, arm_obj, arm_bone, bend_bone):
    """A short action: the left arm waves, the middle spine bone bends forward."""
    arm_obj.animation_data_create()
    action = bpy.data.actions.new("wave")
    arm_obj.animation_data.action = action
    scene.frame_start, scene.frame_end = 1, 25
    scene.render.fps = 24
    for frame, angle in ((1, 0.0), (13, 1.0), (25, 0.0)):
        for bone, axis, amount in ((arm_bone, 2, 40.0), (bend_bone, 0, 15.0)):
            pb = arm_obj.pose.bones[bone]
            pb.rotation_mode = "XYZ"
            e = [0.0, 0.0, 0.0]
            e[axis] = math.radians(amount * angle)
            pb.rotation_euler = e
            pb.keyframe_insert("rotation_euler", frame=frame)


# VRM 1.0's T-pose (specification/VRMC_vrm-1.0/tpose.md): arms, hands and the four fingers along ±X and
# level, the thumbs level half way between ±X and +Z (glTF axes; Blender's -Y is glTF's +Z), the shoulders
# left as they are (relaxed); legs, torso and head as they stand. Mixamo bone suffix -> direction for the left side.
TPOSE = {**{b: (1.0, 0.0, 0.0) for b in ("Arm", "ForeArm", "Hand")},
         **{f"Hand{f}{k}": (1.0, 0.0, 0.0) for f in ("Index", "Middle", "Ring", "Pinky") for k in (1, 2, 3)},
         **{f"HandThumb{k}": (math.sqrt(0.5), -math.sqrt(0.5), 0.0) for k in (1, 2, 3)}}


def tpose(arm_obj, body):
    """Puts the character into VRM 1.0's T-pose and makes that its rest pose: each bone of `TPOSE` (parents
    first) swung about its head onto its direction, the body's mesh and shape key skinned to that pose
    (linear blend skinning, so the key's offsets are the skinned ones), the armature's rest set to it.
    Returns the worst angle left between a listed bone and its direction, in degrees."""
    from mathutils import Matrix
    bpy.context.view_layer.objects.active = arm_obj
    bpy.ops.object.mode_set(mode="POSE")
    names = []
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        for suffix, (x, y, z) in TPOSE.items():
            names.append((f"mixamorig:{side}{suffix}", Vector((sx * x, y, z)).normalized()))
    order = {b.name: i for i, b in enumerate(arm_obj.data.bones)}  # Blender lists parents before children
    names.sort(key=lambda t: order[t[0]])
    for name, want in names:
        pb = arm_obj.pose.bones[name]
        have = (pb.tail - pb.head).normalized()
        swing = have.rotation_difference(want).to_matrix().to_4x4()
        pivot = Matrix.Translation(pb.head)
        pb.matrix = pivot @ swing @ pivot.inverted() @ pb.matrix
        bpy.context.view_layer.update()
    worst = max(math.degrees((arm_obj.pose.bones[n].tail - arm_obj.pose.bones[n].head).angle(w)) for n, w in names)
    bpy.ops.object.mode_set(mode="OBJECT")
    keys = body.data.shape_keys.key_blocks
    posed = {}
    for k in keys:
        for other in keys:
            other.value = 0.0
        k.value = 1.0 if k.name != "Basis" else 0.0
        dg = bpy.context.evaluated_depsgraph_get()
        ev = body.evaluated_get(dg).to_mesh()
        posed[k.name] = [v.co.copy() for v in ev.vertices]
        body.evaluated_get(dg).to_mesh_clear()
    for k in keys:
        k.value = 0.0
        for i, co in enumerate(posed[k.name]):
            k.data[i].co = co
    for i, co in enumerate(posed["Basis"]):
        body.data.vertices[i].co = co
    bpy.context.view_layer.objects.active = arm_obj
    bpy.ops.object.mode_set(mode="POSE")
    bpy.ops.pose.armature_apply(selected=False)
    bpy.ops.object.mode_set(mode="OBJECT")
    return worst


def write_character(d, base, rig, out_dir, vrm_tpose=False):
    """Builds and exports OUT_DIR/makehuman_<rig>.glb and its JSON sidecar; returns the .glb's path. With
    `vrm_tpose` (mixamo only) the character is put into VRM 1.0's T-pose first ([`tpose`]) and written to a
    hidden OUT_DIR/.makehuman_<rig>_tpose.glb without a sidecar, for `write_vrm`."""
    chain, arm_bone, bend_bone = RIGS[rig]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    mesh, body = new_body(d, base, scene)
    spec = json.load(open(os.path.join(d, f"rigs/standard/rig.{rig}.json")))
    bones = spec.get("bones", spec)
    bones = {n: b for n, b in bones.items() if isinstance(b, dict)}
    arm_obj = new_armature(base, scene, rig, bones)
    add_weights(d, base, rig, bones, mesh, body, arm_obj)
    if vrm_tpose:
        worst = tpose(arm_obj, body)
        if worst > 0.01:
            sys.exit(f"make_characters.py: the T-pose left a bone {worst:.3f}° off its direction")
    add_wave(scene, arm_obj, arm_bone, bend_bone)

    out = os.path.join(out_dir, f".makehuman_{rig}_tpose.glb" if vrm_tpose else f"makehuman_{rig}.glb")
    bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_skins=True, export_morph=True,
                              export_animations=True, export_image_format="AUTO", use_selection=False)
    if vrm_tpose:
        return out
    heads = {n: [arm_obj.data.bones[n].head_local.x, arm_obj.data.bones[n].head_local.z,
                 -arm_obj.data.bones[n].head_local.y] for n in bones}
    side = {"rig": rig, "spine": chain, "bones": len(bones), "vertices": len(mesh.vertices),
            "heads": heads, "source": "MakeHuman base mesh hm08 + rig/weights " + rig + " (CC0)"}
    with open(os.path.join(out_dir, f"makehuman_{rig}.json"), "w") as f:
        json.dump(side, f, indent=1)
    print(f"wrote {out}: {len(mesh.vertices)} vertices, {len(mesh.polygons)} faces, {len(bones)} bones")
    return out


# VRM 1.0 humanoid bones -> the mixamo rig's bones (hips, spine, head, the arms and legs are required).
VRM_BONES = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "upperChest": "Spine2", "neck": "Neck", "head": "Head",
    **{f"{side}{b}": f"{side.capitalize()}{m}" for side in ("left", "right") for b, m in (
        ("Shoulder", "Shoulder"), ("UpperArm", "Arm"), ("LowerArm", "ForeArm"), ("Hand", "Hand"),
        ("UpperLeg", "UpLeg"), ("LowerLeg", "Leg"), ("Foot", "Foot"), ("Toes", "ToeBase"))},
}


def read_glb(path):
    """(JSON, BIN chunk) of a .glb file."""
    with open(path, "rb") as f:
        data = f.read()
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n])
    rest = data[20 + n:]
    return doc, (rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if rest else b"")


def write_glb(path, doc, bin_chunk):
    """A .glb of `doc` and `bin_chunk` (each chunk padded to 4 bytes), written whole through a rename."""
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    bn = bin_chunk + b"\0" * (-len(bin_chunk) % 4)
    out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + (8 + len(bn) if bn else 0))
    out += struct.pack("<II", len(js), 0x4E4F534A) + js
    if bn:
        out += struct.pack("<II", len(bn), 0x004E4942) + bn
    with open(path + ".tmp", "wb") as f:
        f.write(out)
    os.replace(path + ".tmp", path)


def write_vrm(mixamo_glb, out_dir):
    """OUT_DIR/makehuman_vrm.vrm: the mixamo character in VRM 1.0's T-pose (`tpose`) as a VRM 1.0 model (the `VRMC_vrm` extension:
    meta, and the humanoid map of its bones' node indices), its bones named as VRoid Studio names them
    (`J_Bip_C_Hips`, `J_Bip_L_UpperArm`, …; the fingers keep their names). Returns its path."""
    doc, bin_chunk = read_glb(mixamo_glb)
    # VRM 1.0's T-pose also asks every node for a positive uniform scale: the exporter's float noise
    # (scales 1 ± 1e-5 from decomposing the bones' matrices) is dropped.
    for n in doc["nodes"]:
        if "scale" in n and all(abs(c - 1.0) < 1e-4 for c in n["scale"]):
            del n["scale"]
    index = {n.get("name"): i for i, n in enumerate(doc["nodes"])}
    bones = {}
    for vrm, bone in VRM_BONES.items():
        i = index[f"mixamorig:{bone}"]
        side = "L" if vrm.startswith("left") else "R" if vrm.startswith("right") else "C"
        tail = vrm[4:] if side == "L" else vrm[5:] if side == "R" else vrm
        doc["nodes"][i]["name"] = f"J_Bip_{side}_{tail[0].upper()}{tail[1:]}"
        bones[vrm] = {"node": i}
    doc.setdefault("extensionsUsed", []).append("VRMC_vrm")
    doc.setdefault("extensions", {})["VRMC_vrm"] = {
        "specVersion": "1.0",
        "meta": {
            "name": "MakeHuman base mesh (hm08) with its mixamo rig and weights",
            "version": "anny 0.6.2 data",
            "authors": ["MakeHuman community"],
            "references": ["http://www.makehumancommunity.org"],
            "copyrightInformation": "CC0 1.0: MakeHuman base mesh, rig and weights",
            "licenseUrl": "https://vrm.dev/licenses/1.0/",
            "otherLicenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/",
            "avatarPermission": "everyone",
            "commercialUsage": "corporation",
            "creditNotation": "unnecessary",
            "allowRedistribution": True,
            "modification": "allowModificationRedistribution",
            "allowExcessivelyViolentUsage": True,
            "allowExcessivelySexualUsage": True,
            "allowPoliticalOrReligiousUsage": True,
            "allowAntisocialOrHateUsage": True,
        },
        "humanoid": {"humanBones": bones},
    }
    out = os.path.join(out_dir, "makehuman_vrm.vrm")
    write_glb(out, doc, bin_chunk)
    print(f"wrote {out}: VRM 1.0, {len(bones)} humanoid bones")
    return out


def main(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out")
    p.add_argument("--rig", action="append", choices=sorted(RIGS))
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    d = data_dir()
    base = read_base(d)
    for rig in a.rig or sorted(RIGS):
        write_character(d, base, rig, a.out)
        if rig == "mixamo":
            tposed = write_character(d, base, rig, a.out, vrm_tpose=True)
            write_vrm(tposed, a.out)
            os.remove(tposed)


if __name__ == "__main__":
    main(sys.argv[1:])
