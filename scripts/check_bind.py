"""Checks characters bound with `spinerig bind` in Blender, against the file they were bound from.

Usage: $SPINERIG_PYTHON scripts/check_bind.py ORIGINAL.glb BOUND.glb PLAYED.glb [ORIGINAL BOUND PLAYED ...]

BOUND.glb is `spinerig bind ORIGINAL.glb -o BOUND.glb`; PLAYED.glb is `spinerig bake CLIP... --onto
BOUND.glb -o PLAYED.glb`. Blender imports each (bone_heuristic='BLENDER'):
- BOUND: one armature holding `sacrum`, the rig's joints and every bone of ORIGINAL but the replaced ones
  (scenes[].extras.spinerig_bind.replaced; a bone named like a chain node comes back as NAME_bone); per
  skinned mesh and vertex, every weight on a bone that stays equals ORIGINAL's (≤ 1e-6), and the weights
  on the chain sum to what the replaced bones had (≤ 1e-5); a VRM 1.0 file's humanoid map (kept by node
  index) still names existing nodes, each bone's nearest mapped ancestor being its parent bone in VRM
  1.0's table (specification/VRMC_vrm-1.0/humanoid.md), and it and ORIGINAL stand in VRM 1.0's T-pose
  (facing +Z, upper and lower arms along ±X and level within 0.5°, positive uniform node scales;
  specification/VRMC_vrm-1.0/tpose.md);
- PLAYED: one armature; per clip one action whose vertebral joint rotations sum to
  extras.spinerig.targets at every key (≤ 0.01°); at every key the whole mesh's volume (signed,
  uncapped: a glTF mesh split at UV seams is closed in space) and the torso's (the triangles weighted at
  least half to the chain, vertices welded by position, each boundary loop closed by a fan to its mean,
  as spinerig's meshcheck::Region) within ±2 % of the bind pose, and no new folds (adjacent triangles
  turning by more than 120° where they do not in the bind pose).
Prints PASS/FAIL lines and `N passed, M failed`.
"""
import json
import math
import os
import sys

import numpy as np
import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_blender import (gltf_locals, key_frames, orthonormal, positions, read_gltf, reset, rest_frames,  # noqa: E402
                           set_frame, skinned_meshes, sums_over_keys, use_action, TOL_SUM)
from checklib import check, finish, quat_to_mat  # noqa: E402

TOL_WEIGHT = 1e-6
TOL_TORSO_VOLUME = 0.02
FOLD_DEGREES = 120.0


def node_worlds(doc):
    """glTF world rest matrices (4×4, column vectors) of every node, from their TRS or matrix."""
    nodes = doc["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    local = []
    for n in nodes:
        if "matrix" in n:
            local.append(np.array(n["matrix"]).reshape(4, 4).T)
            continue
        t = n.get("translation", [0, 0, 0])
        x, y, z, w = n.get("rotation", [0, 0, 0, 1])
        s = n.get("scale", [1, 1, 1])
        m = np.eye(4)
        m[:3, :3] = quat_to_mat(w, x, y, z) @ np.diag(s)
        m[:3, 3] = t
        local.append(m)
    out = {}

    def world(i):
        if i not in out:
            out[i] = (world(parent[i]) @ local[i]) if i in parent else local[i]
        return out[i]
    return [world(i) for i in range(len(nodes))], parent


def import_file(path):
    reset(30)
    res = bpy.ops.import_scene.gltf(filepath=os.path.abspath(path), bone_heuristic="BLENDER", disable_bone_shape=True)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    return res, arms


def vertex_weights(arm):
    """{mesh object name: [ {group name: weight} per vertex ]} of the meshes skinned to `arm`."""
    out = {}
    for ob in skinned_meshes(arm):
        names = {g.index: g.name for g in ob.vertex_groups}
        out[ob.name] = [{names[g.group]: g.weight for g in v.groups if g.weight > 0.0} for v in ob.data.vertices]
    return out


def check_bound(original, bound):
    tag = os.path.basename(bound)
    doc, _ = read_gltf(bound)
    info = doc["scenes"][doc.get("scene", 0)].get("extras", {}).get("spinerig_bind", {})
    replaced = set(info.get("replaced", []))
    check(bool(replaced), f"{tag}: records the replaced bones", str(info))
    res, arms = import_file(original)
    if not check(res == {"FINISHED"} and len(arms) == 1, f"{tag}: Blender imports the original with one armature", f"{res}, {len(arms)}"):
        return
    before = vertex_weights(arms[0])
    old_bones = set(arms[0].data.bones.keys())
    res, arms = import_file(bound)
    if not check(res == {"FINISHED"} and len(arms) == 1, f"{tag}: Blender imports the bound character with one armature",
                 f"{res}, {len(arms)} armatures"):
        return
    arm = arms[0]
    bones = set(arm.data.bones.keys())
    chain = {doc["nodes"][i]["name"] for i, n in enumerate(doc["nodes"]) if "limits" in n.get("extras", {})} | {"sacrum"}
    rename = {b: (b + "_bone" if b + "_bone" in bones and b not in bones else b) for b in old_bones}
    kept = {rename[b] for b in old_bones - replaced}
    check(chain <= bones and kept <= bones and not (replaced - {rename.get(r, r) for r in replaced}) & bones,
          f"{tag}: the armature holds sacrum, the {len(chain) - 1} joints and the {len(kept)} bones that stay, not the replaced ones",
          f"missing {sorted((chain | kept) - bones)[:5]}, replaced still there {sorted(replaced & bones)}")
    after = vertex_weights(arm)
    worst_kept, worst_share, changed, total = 0.0, 0.0, 0, 0
    for name, verts in before.items():
        if not check(name in after and len(after[name]) == len(verts), f"{tag}: mesh `{name}` keeps its {len(verts)} vertices"):
            continue
        for va, vb in zip(verts, after[name]):
            total += 1
            share_a = sum(w for g, w in va.items() if g in replaced)
            share_b = sum(w for g, w in vb.items() if g in chain)
            changed += share_a > 0
            worst_share = max(worst_share, abs(share_a - share_b))
            for g, w in va.items():
                if g not in replaced:
                    worst_kept = max(worst_kept, abs(vb.get(rename.get(g, g), 0.0) - w))
    check(worst_kept <= TOL_WEIGHT, f"{tag}: every weight on a bone that stays is unchanged at {total} vertices (≤ {TOL_WEIGHT})",
          f"worst {worst_kept:.1e}")
    check(worst_share <= 1e-5, f"{tag}: the chain's weights sum to the replaced bones' at the {changed} vertices that had any (≤ 1e-5)",
          f"worst {worst_share:.1e}")
    if "VRMC_vrm" in doc.get("extensions", {}):
        check_vrm_hierarchy(tag, doc)
        check_vrm_tpose(os.path.basename(original), read_gltf(original)[0])
        check_vrm_tpose(tag, doc)


# VRM 1.0's humanoid parent of each bone (specification/VRMC_vrm-1.0/humanoid.md, "Humanoid bone
# parent-child relationship"; non-humanoid nodes may lie between, an absent optional parent is skipped).
VRM_PARENT = {"spine": "hips", "chest": "spine", "upperChest": "chest", "neck": "upperChest", "head": "neck",
              "leftEye": "head", "rightEye": "head", "jaw": "head",
              **{f"{s}{b}": (f"{s}{p}" if p != "upperChest" and p != "hips" else p) for s in ("left", "right") for b, p in (
                  ("Shoulder", "upperChest"), ("UpperArm", "Shoulder"), ("LowerArm", "UpperArm"), ("Hand", "LowerArm"),
                  ("UpperLeg", "hips"), ("LowerLeg", "UpperLeg"), ("Foot", "LowerLeg"), ("Toes", "Foot"))}}


def check_vrm_hierarchy(tag, doc):
    """The bound file's VRMC_vrm humanoid map still names nodes that exist, each bone's nearest humanoid
    ancestor being its parent bone in VRM 1.0's table (the map is kept by node index through bind)."""
    bones = doc["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"]
    nodes = doc["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    bone_of = {b["node"]: name for name, b in bones.items()}
    wrong = []
    for name, b in bones.items():
        if not 0 <= b["node"] < len(nodes):
            wrong.append(f"{name}: node {b['node']} missing")
            continue
        want = VRM_PARENT.get(name)
        while want is not None and want not in bones:
            want = VRM_PARENT.get(want)
        up = parent.get(b["node"])
        while up is not None and up not in bone_of:
            up = parent.get(up)
        if bone_of.get(up) != want:
            wrong.append(f"{name} under {bone_of.get(up)}, not {want}")
    check(not wrong, f"{tag}: the VRM humanoid map's {len(bones)} bones keep VRM 1.0's parent-child relationships", "; ".join(wrong[:4]))


TOL_TPOSE_DEGREES = 0.5


def check_vrm_tpose(tag, doc):
    """VRM 1.0's T-pose (specification/VRMC_vrm-1.0/tpose.md) in the file's rest pose: facing +Z (the left
    upper leg on +X), each upper arm and lower arm along ±X and level (≤ 0.5°), every node's scale positive
    and uniform."""
    bones = doc["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"]
    world, _ = node_worlds(doc)
    at = {name: world[b["node"]][:3, 3] for name, b in bones.items()}
    check(at["leftUpperLeg"][0] > at["rightUpperLeg"][0], f"{tag}: faces +Z (the left upper leg on +X, as VRM 1.0 asks)",
          f"left {at['leftUpperLeg'][0]:+.3f} m, right {at['rightUpperLeg'][0]:+.3f} m")
    worst, where = 0.0, ""
    for side, sx in (("left", 1.0), ("right", -1.0)):
        for a, b in (("UpperArm", "LowerArm"), ("LowerArm", "Hand")):
            d = at[side + b] - at[side + a]
            off = math.degrees(math.acos(max(-1.0, min(1.0, sx * d[0] / np.linalg.norm(d)))))
            if off >= worst:
                worst, where = off, f"{side}{a}"
    check(worst <= TOL_TPOSE_DEGREES, f"{tag}: VRM 1.0 T-pose: upper and lower arms along ±X and level (≤ {TOL_TPOSE_DEGREES}°)",
          f"worst {worst:.3f}° ({where})")
    scales = [(n.get("name"), n["scale"]) for n in doc["nodes"] if "scale" in n]
    bad = [f"{name} {sc}" for name, sc in scales if min(sc) <= 0 or max(sc) - min(sc) > 1e-6]
    check(not bad, f"{tag}: VRM 1.0 T-pose: every node's scale positive and uniform ({len(scales)} nodes with a scale)", "; ".join(bad[:3]))


def edge_pairs(tri):
    """Index pairs of triangles sharing an edge."""
    first = {}
    pairs = []
    for t, (a, b, c) in enumerate(tri):
        for e in ((a, b), (b, c), (c, a)):
            k = (min(e), max(e))
            if k in first:
                pairs.append((first[k], t))
            else:
                first[k] = t
    return np.array(pairs, dtype=np.int64)


def folded(co, tri, pairs):
    n = np.cross(co[tri[:, 1]] - co[tri[:, 0]], co[tri[:, 2]] - co[tri[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    cos = np.sum(n[pairs[:, 0]] * n[pairs[:, 1]], axis=1)
    return cos < math.cos(math.radians(FOLD_DEGREES))


def torso_volume(co, tri, origin):
    a, b, c = co[tri[:, 0]] - origin, co[tri[:, 1]] - origin, co[tri[:, 2]] - origin
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c)))) / 6.0


def boundary_loops(tri, weld):
    """The boundary loops of a triangle patch over welded vertex ids (`weld[v]`: a representative
    vertex), each as representative vertices in the order that makes the fan (v[k+1], v[k], centre) face
    outwards: directed edges whose reverse the patch does not have, chained."""
    w = weld[tri]
    edges = {(int(a), int(b)) for t in w for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])) if a != b}
    nxt = {}
    for a, b in sorted(e for e in edges if (e[1], e[0]) not in edges):
        nxt.setdefault(a, []).append(b)
    loops = []
    for a0 in sorted(nxt):
        while nxt.get(a0):
            lp, a = [], a0
            while nxt.get(a):
                lp.append(a)
                a = nxt[a].pop()
                if a == a0:
                    break
            if len(lp) >= 3:
                loops.append(np.array(lp))
    return loops


def region_volume(co, tri, loops):
    """Volume of the patch `tri` closed by a fan over each of `loops`, about the origin."""
    v = torso_volume(co, tri, np.zeros(3))
    for lp in loops:
        p = co[lp]
        c = p.mean(axis=0)
        v += float(np.sum(np.einsum("ij,ij->i", np.roll(p, -1, axis=0), np.cross(p, c)))) / 6.0
    return v


def played_body(arm, names):
    """The armature's largest skinned mesh and its triangles, adjacent pairs, torso triangles (at least half
    weighted to the chain `names`) and the torso's boundary loops over welded vertices."""
    body = max(skinned_meshes(arm), key=lambda o: len(o.data.vertices))
    me = body.data
    me.calc_loop_triangles()
    tri = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", tri)
    tri = tri.reshape(-1, 3)
    chain_set = set(names)
    gname = {g.index: g.name for g in body.vertex_groups}
    share = np.array([sum(g.weight for g in v.groups if gname[g.group] in chain_set) for v in me.vertices])
    torso = tri[np.all(share[tri] >= 0.5, axis=1)]
    pairs = edge_pairs(tri)
    # Vertices at one bind position (split at UV seams) are one vertex of the torso's boundary.
    local = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", local)
    _, first, inverse = np.unique(local.reshape(-1, 3), axis=0, return_index=True, return_inverse=True)
    loops = boundary_loops(torso, first[inverse.reshape(-1)])
    return body, tri, torso, pairs, loops


def bind_pose(arm, body, tri, torso, pairs, loops):
    """The torso's and the whole mesh's volume and the folds in the bind pose: the armature at rest, the
    shape keys at the basis (as check_blender.rest_mesh_state); the pose is restored afterwards."""
    me = body.data
    arm.data.pose_position = "REST"
    lock, active = body.show_only_shape_key, body.active_shape_key_index
    if me.shape_keys:
        body.show_only_shape_key, body.active_shape_key_index = True, 0
    bpy.context.view_layer.update()
    co0 = positions(body)
    v0 = region_volume(co0, torso, loops)
    # The whole mesh's signed volume (no caps: a glTF mesh split at UV seams is closed in space, and
    # capping its seams as if they were holes would add false faces).
    b0 = torso_volume(co0, tri, np.zeros(3))
    fold0 = folded(co0, tri, pairs)
    arm.data.pose_position = "POSE"
    body.show_only_shape_key, body.active_shape_key_index = lock, active
    bpy.context.view_layer.update()
    return v0, b0, fold0


def check_clip(tag, frames, body, tri, torso, pairs, loops, rest, name):
    """Volumes (whole mesh and torso) and new folds over the keys `frames` of clip `name` (its action in
    use), against the bind pose `rest` = (torso volume, whole volume, folds)."""
    v0, b0, fold0 = rest
    worst, new_folds, at, fold_at, whole = 0.0, 0, None, None, 0.0
    for fr in frames:
        set_frame(fr)
        co = positions(body)
        wb = torso_volume(co, tri, np.zeros(3)) / b0 - 1.0
        whole = wb if abs(wb) > abs(whole) else whole
        e = region_volume(co, torso, loops) / v0 - 1.0
        if abs(e) >= abs(worst):
            worst, at = e, fr
        f = int(np.sum(folded(co, tri, pairs) & ~fold0))
        if f > new_folds:
            new_folds, fold_at = f, fr
    check(abs(whole) <= TOL_TORSO_VOLUME, f"{tag}: `{name}`: the whole mesh's volume within ±{TOL_TORSO_VOLUME * 100:.0f} % of the bind pose at {len(frames)} keys",
          f"worst {whole * 100:+.2f} % of {b0 * 1000:.1f} L")
    check(abs(worst) <= TOL_TORSO_VOLUME, f"{tag}: `{name}`: the torso's volume within ±{TOL_TORSO_VOLUME * 100:.0f} % of the bind pose at {len(frames)} keys",
          f"worst {worst * 100:+.2f} % at frame {at} of {v0 * 1000:.1f} L")
    folds = f"{new_folds} new folds (> {FOLD_DEGREES:.0f}°) at the worst key" + (f", frame {fold_at}" if fold_at is not None else "")
    check(new_folds == 0, f"{tag}: `{name}`: no new folds (> {FOLD_DEGREES:.0f}°) at {len(frames)} keys", folds)


def check_played(played):
    tag = os.path.basename(played)
    doc, _ = read_gltf(played)
    worlds, parent = node_worlds(doc)
    nodes = doc["nodes"]
    joints = [i for i, n in enumerate(nodes) if "limits" in n.get("extras", {})]
    sacrum = next(i for i, n in enumerate(nodes) if n.get("name") == "sacrum")
    chain = [sacrum] + joints
    names = [nodes[i]["name"] for i in chain]
    parents = {nodes[i]["name"]: (nodes[parent[i]]["name"] if parent.get(i) in chain else None) for i in chain}
    rest_w = {nodes[i]["name"]: orthonormal(worlds[i]) for i in chain}
    anims = [a for a in doc.get("animations", []) if "spinerig" in a.get("extras", {})]
    reset(anims[0]["extras"]["spinerig"]["fps"] if anims else 30)
    res = bpy.ops.import_scene.gltf(filepath=os.path.abspath(played), bone_heuristic="BLENDER", disable_bone_shape=True)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    if not check(res == {"FINISHED"} and len(arms) == 1, f"{tag}: Blender imports the played character with one armature", f"{len(arms)}"):
        return
    arm = arms[0]
    rest_f = rest_frames(arm, names)
    if not check(len(skinned_meshes(arm)) >= 1, f"{tag}: a mesh is skinned to the armature"):
        return
    body, tri, torso, pairs, loops = played_body(arm, names)
    rest = bind_pose(arm, body, tri, torso, pairs, loops)
    check(rest[0] > 0, f"{tag}: the torso ({len(torso)} of {len(tri)} triangles, {len(loops)} boundary loops closed by fans) has a positive volume",
          f"{rest[0] * 1000:.2f} L")
    actions = {a.name: a for a in bpy.data.actions}
    for a in anims:
        name = a["name"]
        act = actions.get(name) or next((x for n, x in actions.items() if n.startswith(name)), None)
        if not check(act is not None, f"{tag}: action for `{name}`"):
            continue
        targets = [np.array(t) for t in a["extras"]["spinerig"]["targets"]]
        frames = key_frames(act)
        if not check(len(frames) == len(targets), f"{tag}: `{name}` has one key per target ({len(targets)})", f"{len(frames)}"):
            continue
        use_action(arm, act)
        sums_over_keys(tag, f"`{name}`", arm, names, parents, rest_w, rest_f, frames, targets)
        check_clip(tag, frames, body, tri, torso, pairs, loops, rest, name)


def main(argv):
    if not argv or len(argv) % 3:
        sys.exit(__doc__)
    for k in range(0, len(argv), 3):
        original, bound, played = argv[k:k + 3]
        check_bound(original, bound)
        check_played(played)
    finish()


if __name__ == "__main__":
    main(sys.argv[1:])
