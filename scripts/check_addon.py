"""Headless checks of the Blender extension (blender/): installs it from its zip into a fresh user
folder, enables it, builds and imports assets with it, bends live, and checks what an animator relies on.

Usage: $SPINERIG_PYTHON scripts/check_addon.py EXTENSION.zip OUTDIR [--render PNG]
  (BLENDER_USER_RESOURCES must point to an empty folder: scripts/test.sh makes one.)
Prints PASS/FAIL lines and `N passed, M failed`. The joint angles are read back from the evaluated
bones with the same frame recovery as check_blender.py (independent of the add-on's own maths):
W_j(t) = C⁻¹·F_j(t)·F_j(rest)⁻¹·C·W_j(rest), W_j(rest) from the glTF inverse bind matrices.
"""
import math
import os
import re
import sys
import textwrap
import types

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
import mathutils  # noqa: E402
import numpy as np  # noqa: E402

from check_blender import accessor_floats, bl_mat, orthonormal, read_gltf  # noqa: E402
from checklib import boundary_loops, check, finish, volume, yxz_angles  # noqa: E402

C = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)  # glTF -> Blender
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("SPINERIG_BIN", os.path.join(ROOT, "target", "release", "spinerig"))


def gltf_rest(path):
    """Joint names (skin order), parents and glTF world rest rotations from a glTF file."""
    doc, bin_ = read_gltf(path)
    skin = doc["skins"][0]
    nodes = doc["nodes"]
    names = [nodes[i]["name"] for i in skin["joints"]]
    parent_of = {c: i for i, nd in enumerate(nodes) for c in nd.get("children", [])}
    parents = {nodes[j]["name"]: (nodes[parent_of[j]]["name"] if parent_of.get(j) in skin["joints"] else None) for j in skin["joints"]}
    ibm = accessor_floats(doc, bin_, skin["inverseBindMatrices"])
    rest_w = {n: orthonormal(np.linalg.inv(np.array(m).reshape(4, 4).T)) for n, m in zip(names, ibm)}
    return doc, names, parents, rest_w


def joint_angles(arm, names, parents, rest_w, rest_f):
    """glTF-space local joint angles (f, a, l) of the evaluated pose, per joint name."""
    bpy.context.view_layer.update()
    mw = bl_mat(arm.matrix_world)
    world = {}
    for n in names:
        f = orthonormal(mw @ bl_mat(arm.pose.bones[n].matrix))
        world[n] = C.T @ f @ rest_f[n].T @ C @ rest_w[n]
    out = {}
    for n in names:
        p = parents[n]
        if p is None:
            continue
        out[n] = yxz_angles(world[p].T @ world[n])
    return out


def rest_frames(arm, names):
    mw = bl_mat(arm.matrix_world)
    return {n: orthonormal(mw @ bl_mat(arm.data.bones[n].matrix_local)) for n in names}


def mesh_volume(mesh):
    deps = bpy.context.evaluated_depsgraph_get()
    ev = mesh.evaluated_get(deps)
    m = ev.to_mesh()
    co = np.array([v.co[:] for v in m.vertices])
    m.calc_loop_triangles()
    tri = np.array([t.vertices[:] for t in m.loop_triangles])
    ev.to_mesh_clear()
    loops, _ = boundary_loops(tri)
    return volume(co, tri, loops)


def install(zip_path):
    res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    check(res == {"FINISHED"}, "the extension installs from its zip", str(res))
    check(hasattr(bpy.ops, "spinerig") and hasattr(bpy.types.Object, "spinerig_bend"), "the extension is enabled (operators, panel settings)")
    import spinerig
    where = os.path.realpath(spinerig.__file__)
    check(os.path.realpath(os.environ["BLENDER_USER_RESOURCES"]) in where, "`import spinerig` loads the bundled wheel", where)
    return spinerig


def main(argv):
    zip_path, outdir = os.path.abspath(argv[0]), os.path.abspath(argv[1])
    render = argv[argv.index("--render") + 1] if "--render" in argv else None
    os.makedirs(outdir, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    spinerig = install(zip_path)
    t = build_male95(outdir, spinerig)
    check_setup(t, spinerig)
    t.rest_f = rest_frames(t.arm, t.names)
    ad = t.arm.animation_data
    saved = (ad.action, ad.action_slot) if ad else (None, None)
    if ad:
        ad.action = None
    check_live_bend(t, spinerig)
    check_drivers(t, spinerig)
    check_hand_limits(t)
    if ad:
        ad.action, ad.action_slot = saved
    check_clips(t, spinerig)
    check_bake_and_key(t, spinerig)
    if render:
        s = t.arm.spinerig_bend
        render_panel(t.arm, t.mesh, render, (s.flexion, s.axial, s.lateral))
    # --- the torso body: another skeleton (no figure bones), the same set-up
    check_torso(outdir, spinerig)
    # --- every clip of a .usda through the extension's import
    check_usd_clips(outdir, spinerig)
    # --- default imports play each clip in its real duration
    check_default_imports(outdir, spinerig)
    # --- last, with the extension disabled: plain USD import and the README's one-step fix
    check_plain_usd_fps(outdir, spinerig)
    finish()


def build_male95(outdir, spinerig):
    """Build in place from a built-in rig (the add-on bakes the built-in clips and imports them); returns
    what the checks share: the armature, its mesh, and the glTF rest frames of the same asset."""
    res = bpy.ops.spinerig.build(rig="male-95", fps=30)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    check(res == {"FINISHED"} and len(arms) == 1, "Build makes one armature from male-95", str(res))
    t = types.SimpleNamespace(arm=arms[0], scene=bpy.context.scene)
    glb = os.path.join(outdir, "addon_male-95.glb")
    spinerig.bake(list(spinerig.BUILTIN_CLIPS), glb, rig="male-95", fps=30)
    t.doc, t.names, t.parents, t.rest_w = gltf_rest(glb)
    t.rig = spinerig.rig("male-95")
    t.lim = {j["name"]: j["limits"] for j in t.rig["joints"]}
    t.joints = [n for n in t.names if n in t.lim]  # the vertebral joints (the figure's other bones are not the rig's)
    t.mesh = next(o for o in bpy.data.objects if o.type == "MESH" and any(m.type == "ARMATURE" and m.object == t.arm for m in o.modifiers))
    t.keys = t.mesh.data.shape_keys
    return t


def angles(t):
    return joint_angles(t.arm, t.names, t.parents, t.rest_w, t.rest_f)


def check_setup(t, spinerig):
    """The set-up for animators: connected chain, helpers, locks, constraints, collections, display, drivers."""
    arm, bones, joints = t.arm, t.arm.data.bones, t.joints
    # Every joint bone runs from its joint to the next one up, connected; each parent joint's frame helper
    # carries the joint's rest frame (the glTF node's world rotation, +Y up -> +Z up), head on the joint.
    cz = mathutils.Matrix.Rotation(math.pi / 2, 4, "X").to_quaternion()
    skel = spinerig.skeleton("male-95", body="figure")
    at = {n: i for i, n in enumerate(skel["names"])}
    chain = [n for n in joints if bones[n].parent is not None and bones[n].parent.name in t.lim]
    gap = max((bones[n].head_local - bones[n].parent.tail_local).length for n in chain)
    check(all(bones[n].use_connect for n in chain) and len(chain) == len(joints) - 1 and gap <= 1e-6,
          f"the chain is connected: {len(chain)} joint bones on their parent's tail", f"worst gap {gap:.1e} m")
    helpers = [n for n in joints if f"MCH-frame-{n}" in bones]
    frame_err = max(math.degrees(bones[f"MCH-frame-{n}"].matrix_local.to_quaternion().rotation_difference(
        cz @ mathutils.Quaternion(skel["rest_world"][at[n]])).angle) for n in helpers)
    check(len(helpers) == len(joints) - 1 and frame_err <= 1e-3,
          f"a frame helper per parent joint carries its joint's frame (X flexion, Y axial, Z lateral): {len(helpers)}", f"worst {frame_err:.1e}°")
    tilt = max(math.degrees(bones[n].matrix_local.to_quaternion().rotation_difference(
        cz @ mathutils.Quaternion(skel["rest_world"][at[n]])).angle) for n in joints)
    check(all(not bones[b.name].use_deform and b.hide for b in bones if b.name.startswith("MCH-")),
          "helpers are hidden and do not deform", f"joint bones tilted off their joint's frame by at most {tilt:.2f}°")
    check(all(all(arm.pose.bones[n].lock_location) for n in t.names), "every bone's location is locked")
    want = ["spinerig untilt", "spinerig limits", "spinerig tilt"]
    ok = 0
    for n in chain + [joints[-1]]:
        pb = arm.pose.bones[n]
        cons = list(pb.constraints)
        space = "sacrum" if pb.parent.name == "sacrum" else f"MCH-frame-{pb.parent.name}"
        ok += ([c.name for c in cons] == want and cons[1].type == "LIMIT_ROTATION" and cons[1].owner_space == "CUSTOM"
               and cons[1].space_subtarget == space and cons[1].euler_order == "ZXY"
               and all(c.type == "COPY_ROTATION" and c.mix_mode == "AFTER" for c in (cons[0], cons[2])))
    check(ok == len(joints), f"per joint bone: untilt, Limit Rotation (ZXY, in its parent joint's frame), tilt: {ok}")
    colls = {c.name: [b.name for b in c.bones] for c in arm.data.collections_all}
    want = {"Root", "Cervical", "Thoracic", "Lumbar"}
    check(want <= set(colls) and set(colls["Lumbar"]) == {n for n in joints if n.startswith("L")}, "bone collections per spine region",
          str({k: len(v) for k, v in colls.items()}))
    check(arm.data.display_type == "OCTAHEDRAL" and not any(pb.custom_shape for pb in arm.pose.bones)
          and min(bones[n].length for n in joints) > 0.01, "readable bones: octahedral, no bead shapes, ≥ 1 cm long",
          f"shortest {min(bones[n].length for n in joints) * 1000:.1f} mm")
    drivers = [d for d in (t.keys.animation_data.drivers if t.keys.animation_data else [])]
    check(len(drivers) == 2 * len(joints), f"a driver on every corrective shape key: {len(drivers)}")
    lfr = arm.pose.bones["L5_S1"]["limits_from_rest"]
    l5 = next(j for j in t.rig["joints"] if j["name"] == "L5_S1")
    check(abs(lfr["flexion"][1] - (l5["limits"]["flexion"][1] - l5["rest"]["flexion"])) < 1e-9,
          "limits_from_rest = limits − rest on the bones", str(lfr.to_dict()))


def check_live_bend(t, spinerig):
    """Live Bendspine: every change of the panel poses the spine through the module."""
    s = t.arm.spinerig_bend
    worst = 0.0
    targets = [(-52, 58, -7), (3, -42, 23), (40, 10, -20), (-30, -60, 60)]
    for tg in targets:
        s.flexion, s.axial, s.lateral = tg
        got = angles(t)
        sums = np.sum([got[n] for n in t.joints], axis=0)
        expect = spinerig.bend(tg, "male-95")["sum"]
        worst = max(worst, max(abs(sums[k] - expect[d]) for k, d in enumerate(("flexion", "axial", "lateral"))))
    check(worst <= 0.01, f"live bend: the evaluated bones sum to the target at {len(targets)} targets (constraints on, ≤ 0.01°)", f"worst {worst:.2e}°")
    s.range_from, s.range_to, s.initiator, s.resistor, s.resistance, s.zero_interp = "T12_L1", "L5_S1", "L4_L5", "L1_L2", 0.5, False
    s.flexion, s.axial, s.lateral = 20, 5, 5
    r = spinerig.bend((20, 5, 5), "male-95", from_="T12_L1", to="L5_S1", initiator="L4_L5", resistor="L1_L2", resistance=0.5, zero_interp=False)
    got = angles(t)
    err = max(abs(got[j["name"]][k] - j[d]) for j in r["joints"] for k, d in enumerate(("flexion", "axial", "lateral")))
    check(err <= 0.01, "live bend with range, initiator, resistor, resistance, zero interpolation off: every joint as spinerig.bend", f"worst {err:.2e}°")
    top = [j for j in t.rig["joints"]][:[j["name"] for j in t.rig["joints"]].index("T12_L1")]
    frozen = max(abs(got[j["name"]][k] - j["rest"][d]) for j in top for k, d in enumerate(("flexion", "axial", "lateral")))
    check(frozen <= 0.01, "joints outside the range stay at rest", f"worst {frozen:.2e}°")


def check_drivers(t, spinerig):
    """Drivers: the correctives follow the bones (a hand-made pose keeps its volume)."""
    s, keys, mesh = t.arm.spinerig_bend, t.keys, t.mesh
    s.range_from, s.range_to, s.initiator, s.resistor, s.resistance, s.zero_interp = "__first__", "__last__", "__auto__", "__none__", 0.0, True
    s.flexion, s.axial, s.lateral = 80, 0, 0
    bpy.context.view_layer.update()
    want_w = spinerig.corrective_weights(spinerig.bend((80, 0, 0), "male-95"), "male-95")
    got_w = {kb.name: kb.value for kb in keys.key_blocks[1:]}
    err = max(abs(got_w[k] - w) for k, w in want_w.items())
    check(err <= 1e-3 and max(got_w.values()) > 0.5, "drivers: shape-key values = spinerig's corrective weights at 80° flexion (≤ 1e-3)", f"worst {err:.1e}, max {max(got_w.values()):.2f}")
    s.flexion, s.axial, s.lateral = 40, 30, 25
    bpy.context.view_layer.update()
    want_w = spinerig.corrective_weights(spinerig.bend((40, 30, 25), "male-95"), "male-95")
    err_mixed = max(abs(keys.key_blocks[k].value - w) for k, w in want_w.items())
    check(err_mixed <= 0.05, "drivers with axial and lateral too: within 0.05 of spinerig's weights", f"worst {err_mixed:.3f}")
    relax = [kb.name for kb in keys.key_blocks if kb.name.startswith("relax_")]
    check(bool(relax), "the figure carries relax shapes (pose-space correctives of the strong twists)", ", ".join(relax))
    example = max(relax, key=lambda n: abs(float(n.split("_")[2][1:])))
    target = [(-1 if p[0] == "m" else 1) * float(p[1:]) for p in example.split("_")[1:]]
    s.flexion, s.axial, s.lateral = target
    bpy.context.view_layer.update()
    want = spinerig.corrective_weights(spinerig.bend(target, "male-95"), "male-95", shapes=relax)
    err_relax = max(abs(keys.key_blocks[n].value - want[n]) for n in relax)
    check(err_relax <= 1e-4 and keys.key_blocks[example].value > 0.99, f"live bend to {target}: the relax shapes at spinerig's weights, {example} at 1",
          f"worst {err_relax:.1e}")
    s.live = False
    for pb in t.arm.pose.bones:
        pb.rotation_quaternion = (1, 0, 0, 0)
    v0 = mesh_volume(mesh)
    # a hand pose: every lumbar and lower thoracic bone flexed 12° about its local X (beyond the limits)
    for n in t.joints[-8:]:
        t.arm.pose.bones[n].rotation_mode = "XYZ"
        t.arm.pose.bones[n].rotation_euler = (math.radians(12), 0, 0)
    v1 = mesh_volume(mesh)
    mute = [kb.mute for kb in keys.key_blocks]
    for kb in keys.key_blocks[1:]:
        kb.mute = True
    v_plain = mesh_volume(mesh)
    for kb, m in zip(keys.key_blocks, mute):
        kb.mute = m
    check(abs(v1 / v0 - 1) <= 0.05, "a hand pose (8 joints flexed by hand) keeps its volume within ±5 % through the drivers",
          f"{(v1 / v0 - 1) * 100:+.2f} % (without the correctives {(v_plain / v0 - 1) * 100:+.2f} %)")


def check_hand_limits(t, tag=""):
    """Constraints hold a hand pose within the limits; a location set on a chain bone moves nothing."""
    arm, joints, lim = t.arm, t.joints, t.lim
    over = 0.0
    for n in joints:
        pb = arm.pose.bones[n]
        pb.rotation_mode = "ZXY"
        pb.rotation_euler = (math.radians(25), math.radians(-20), math.radians(30))
    got = angles(t)
    for n in joints:
        for k, d in enumerate(("flexion", "axial", "lateral")):
            lo, hi = lim[n][d]
            over = max(over, got[n][k] - hi, lo - got[n][k])
    check(over <= 0.01, tag + "constraints hold a hand pose far past the limits within them (≤ 0.01°)", f"worst overshoot {over:.2e}°")
    # The tilt pair is what makes the box exact on the connected (tilted) bones: without it the same box
    # lets the pose past the limits.
    pair = [c for n in joints for c in arm.pose.bones[n].constraints if c.type == "COPY_ROTATION"]
    for c in pair:
        c.mute = True
    got = angles(t)
    untilted = max(max(got[n][k] - lim[n][d][1], lim[n][d][0] - got[n][k]) for n in joints for k, d in enumerate(("flexion", "axial", "lateral")))
    for c in pair:
        c.mute = False
    check(untilted > 0.01, tag + "without the untilt/tilt pair the box in the joint's frame is not exact on the connected bones",
          f"worst overshoot {untilted:.3f}°")
    for n in joints:
        for con in arm.pose.bones[n].constraints:
            con.mute = True
    got = angles(t)
    beyond = max(got[n][0] - lim[n]["flexion"][1] for n in joints)
    check(beyond > 5, tag + "without the constraints the same hand pose is past the limits", f"{beyond:.1f}° past a flexion limit")
    for n in joints:
        for con in arm.pose.bones[n].constraints:
            con.mute = False
        pb = arm.pose.bones[n]
        pb.rotation_euler = (0, 0, 0)
        pb.rotation_mode = "QUATERNION"
    bpy.context.view_layer.update()
    heads = {n: arm.pose.bones[n].head.copy() for n in joints}
    for n in joints[1:]:  # all but the bottom one, which hangs unconnected from the locked sacrum
        arm.pose.bones[n].location = (0.05, -0.05, 0.05)
    bpy.context.view_layer.update()
    moved = max((arm.pose.bones[n].head - heads[n]).length for n in joints)
    check(moved <= 1e-6, tag + "a location typed into every connected chain bone moves no vertebra", f"worst {moved:.1e} m")
    for n in joints:
        arm.pose.bones[n].location = (0, 0, 0)


def check_clips(t, spinerig):
    """Switching a clip switches the armature's and the shape keys' animation, fps and range."""
    arm, scene, keys = t.arm, t.scene, t.keys
    clips = [c.name for c in arm.spinerig_clips]
    check(sorted(clips) == sorted(spinerig.BUILTIN_CLIPS), "the clip list holds the three built-in clips", str(clips))
    for i, c in enumerate(arm.spinerig_clips):
        arm.spinerig_clip_index = i
        kad = keys.animation_data
        ok = (arm.animation_data.action == c.action and kad.action == c.action
              and arm.animation_data.action_slot.target_id_type == "OBJECT" and kad.action_slot.target_id_type == "KEY")
        secs = (scene.frame_end - scene.frame_start) / scene.render.fps
        real = spinerig.play(c.name, "male-95", fps=30)["duration"]
        check(ok, f"clip {c.name}: armature and shape keys both play it (OBJECT and KEY slots)")
        check(abs(secs - real) < 1e-6 and scene.render.fps == 30, f"clip {c.name}: scene {scene.render.fps} fps, frames {scene.frame_start}..{scene.frame_end} = {secs:.2f} s (clip {real:.2f} s)")
        # The imported keys, re-expressed for the reoriented bones, still give the clip's poses.
        anim = next(a for a in t.doc["animations"] if a["name"] == c.name)
        tg = anim["extras"]["spinerig"]["targets"]
        worst = 0.0
        for k in range(0, len(tg), max(1, len(tg) // 12)):
            scene.frame_set(k)
            got = angles(t)
            sums = np.sum([got[n] for n in t.joints], axis=0)
            worst = max(worst, max(abs(sums[i] - tg[k][i]) for i in range(3)))
        check(worst <= 0.01, f"clip {c.name}: the bones sum to the clip's targets at 13 keys after the set-up (≤ 0.01°)", f"worst {worst:.2e}°")


def check_bake_and_key(t, spinerig):
    """Bake clip keys a clip onto the armature as a new action; Key keys every joint bone."""
    arm, scene = t.arm, t.scene
    res = bpy.ops.spinerig.bake_clip(clip="circle")
    act = arm.animation_data.action
    check(res == {"FINISHED"} and act.name.startswith("circle") and act != next(c.action for c in arm.spinerig_clips if c.name == "circle"),
          "Bake clip keys a new action", act.name)
    p = spinerig.play("circle", "male-95", fps=scene.render.fps)
    worst = 0.0
    for k in (0, len(p["frames"]) // 3, len(p["frames"]) // 2, len(p["frames"]) - 1):
        scene.frame_set(k)
        got = angles(t)
        sums = np.sum([got[n] for n in t.joints], axis=0)
        worst = max(worst, max(abs(sums[i] - p["targets"][k][i]) for i in range(3)))
    check(worst <= 0.01, "the baked action's bones sum to the clip's targets (≤ 0.01°)", f"worst {worst:.2e}°")
    arm.animation_data.action = None
    s = arm.spinerig_bend
    s.live = True
    s.flexion, s.axial, s.lateral = 45, 40, 25
    scene.frame_set(7)
    res = bpy.ops.spinerig.key()
    act = arm.animation_data.action
    keyed = {fc.data_path for fc in act.fcurves} if act and hasattr(act, "fcurves") else set()
    if act and not keyed:
        for layer in act.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    keyed |= {fc.data_path for fc in bag.fcurves}
    check(res == {"FINISHED"} and len(keyed) == len(t.joints), f"Key keys every joint bone's rotation: {len(keyed)}")


def fresh_scene():
    """An empty scene at Blender's defaults (24 fps, frames 1..250), the extension still enabled
    (read_factory_settings would disable it)."""
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for coll in (bpy.data.actions, bpy.data.meshes, bpy.data.armatures, bpy.data.shape_keys, bpy.data.collections):
        for item in list(coll):
            if hasattr(coll, "remove"):
                coll.remove(item)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start, scene.frame_end = 1, 250


def check_torso(outdir, spinerig):
    """A `--body torso` asset imports through the extension with the same connected chain and exact limits."""
    glb = os.path.join(outdir, "addon_torso.glb")
    spinerig.bake(["roll"], glb, rig="female-5", body="torso")
    fresh_scene()
    res = bpy.ops.spinerig.import_asset(filepath=glb)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    check(res == {"FINISHED"} and len(arms) == 1, "Import of a torso .glb: one armature", f"{len(arms)} armatures")
    t = types.SimpleNamespace(arm=arms[0])
    t.doc, t.names, t.parents, t.rest_w = gltf_rest(glb)
    t.lim = {j["name"]: j["limits"] for j in spinerig.rig("female-5")["joints"]}
    t.joints = [n for n in t.names if n in t.lim]
    t.rest_f = rest_frames(t.arm, t.names)
    check(not rig_data_is_figure(t.arm), "the torso's armature is taken for the torso (the helpers are not figure bones)")
    t.arm.animation_data.action = None
    check_hand_limits(t, "female-5 torso: ")


def rig_data_is_figure(arm):
    import bl_ext.user_default.spinerig as addon
    return addon.rig_data(arm).figure


def check_usd_clips(outdir, spinerig):
    """The extension's USD import brings in every clip of a .usda, not only the bound one."""
    usda = os.path.join(outdir, "addon_clips.usda")
    spinerig.bake(list(spinerig.BUILTIN_CLIPS), usda, rig="female-5")
    fresh_scene()
    res = bpy.ops.spinerig.import_asset(filepath=usda)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    check(res == {"FINISHED"} and len(arms) == 1, "Import of a .usda with three clips: one armature", f"{len(arms)} armatures")
    arm = arms[0]
    scene = bpy.context.scene
    clips = sorted(c.name for c in arm.spinerig_clips)
    check(clips == sorted(spinerig.BUILTIN_CLIPS), "the .usda import lists every clip (Blender's importer alone reads only the bound one)", str(clips))
    rest_f = rest_frames(arm, [b.name for b in arm.data.bones])
    skel = spinerig.skeleton("female-5", body="figure")  # the default asset's skeleton
    names = [n for n in skel["names"] if n != "head"]
    parents = {n: (skel["names"][p] if p is not None else None) for n, p in zip(skel["names"], skel["parents"])}
    rest_w = {}
    for n, q in zip(skel["names"], skel["rest_world"]):
        w, x, y, z = q
        rest_w[n] = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    rig_joints = {j["name"] for j in spinerig.rig("female-5")["joints"]}
    joints = [n for n in names if n in rig_joints]
    for i, c in enumerate(arm.spinerig_clips):
        arm.spinerig_clip_index = i
        p = spinerig.play(c.name, "female-5")
        secs = (scene.frame_end - scene.frame_start) / scene.render.fps
        worst = 0.0
        for k in range(0, len(p["targets"]), max(1, len(p["targets"]) // 10)):
            scene.frame_set(k)
            got = joint_angles(arm, names, parents, rest_w, rest_f)
            sums = np.sum([got[n] for n in joints], axis=0)
            worst = max(worst, max(abs(sums[d] - p["targets"][k][d]) for d in range(3)))
        check(abs(secs - p["duration"]) < 1e-6 and worst <= 0.01,
              f".usda clip {c.name}: {secs:.2f} s at {scene.render.fps} fps, bones sum to its targets (≤ 0.01°)", f"worst {worst:.2e}°")
    # The same exact limits on an armature from Blender's USD importer (bones +Y up, the object turned).
    arm.animation_data.action = None
    lim = {j["name"]: j["limits"] for j in spinerig.rig("female-5")["joints"]}
    t = types.SimpleNamespace(arm=arm, names=names, parents=parents, rest_w=rest_w, rest_f=rest_f, joints=joints, lim=lim)
    check_hand_limits(t, "female-5 from .usda: ")


def import_usd_action(usda):
    """File > Import > USD with default options into a fresh scene: the scene and the frames its armature's
    action spans."""
    fresh_scene()
    bpy.ops.wm.usd_import(filepath=usda)
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    lo, hi = arm.animation_data.action.frame_range
    return bpy.context.scene, hi - lo


def check_default_imports(outdir, spinerig):
    for fps in (30, 24):
        usda = os.path.join(outdir, f"addon_roll_{fps}.usda")
        glb = os.path.join(outdir, f"addon_clips_{fps}.glb")
        spinerig.bake(["roll"], usda, fps=fps)
        spinerig.bake(list(spinerig.BUILTIN_CLIPS), glb, fps=fps)
        # File > Import > USD with default options, the extension enabled (its USD hook sets the fps).
        scene, frames = import_usd_action(usda)
        secs = frames / (scene.render.fps / scene.render.fps_base)
        check(abs(secs - 10.0) < 1e-6, f"default USD import ({fps} fps file): the roll plays in {secs:.3f} s (scene {scene.render.fps} fps, frames {scene.frame_start}..{scene.frame_end})")
        # File > Import > glTF with default options: every action plays in its clip's seconds.
        fresh_scene()
        scene = bpy.context.scene
        bpy.ops.import_scene.gltf(filepath=glb)
        arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
        mesh = next(o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys)
        for clip in spinerig.BUILTIN_CLIPS:
            act = bpy.data.actions[clip]
            lo, hi = act.frame_range
            secs = (hi - lo) / scene.render.fps
            real = spinerig.play(clip, fps=fps)["duration"]
            check(abs(secs - real) < 1e-6, f"default glTF import ({fps} fps file, scene {scene.render.fps} fps): {clip} plays in {secs:.3f} s = its {real:.3f} s")
            # picking the clip for the armature (as in the Action Editor) switches the shape keys too
            arm.animation_data.action = act
            arm.animation_data.action_slot = next(sl for sl in act.slots if sl.target_id_type == "OBJECT")
            scene.frame_set(int(lo) + 1)
            kad = mesh.data.shape_keys.animation_data
            check(kad.action == act and kad.action_slot.target_id_type == "KEY",
                  f"default glTF import: picking {clip} for the armature puts it on the shape keys too", f"shape keys play {kad.action.name if kad.action else None}")


def readme_snippet(marker, lang="python"):
    """The code block after `<!-- marker -->` in the README."""
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        m = re.search(rf"<!-- {marker} -->\s*```{lang}\n(.*?)```", f.read(), re.S)
    check(m is not None, f"the README has a {lang} snippet after <!-- {marker} -->")
    return textwrap.dedent(m.group(1)) if m else ""


def check_plain_usd_fps(outdir, spinerig):
    """Without the extension Blender's USD importer keeps the scene's 24 fps (time codes read as frames);
    the README's snippet sets the scene's fps from the stage's `spinerig:fps` in one step."""
    res = bpy.ops.preferences.addon_disable(module="bl_ext.user_default.spinerig")
    check(res == {"FINISHED"} and not hasattr(bpy.types.Object, "spinerig_bend"), "the extension disables", str(res))
    usda = os.path.join(outdir, "addon_roll_30.usda")
    scene, frames = import_usd_action(usda)
    before = frames / (scene.render.fps / scene.render.fps_base)
    code = readme_snippet("blender-usd-fps")
    exec(compile(code, "README.md (blender-usd-fps)", "exec"), {})
    secs = frames / (scene.render.fps / scene.render.fps_base)
    check(abs(before - 12.5) < 1e-6 and abs(secs - 10.0) < 1e-6,
          f"plain USD import without the extension: the 30 fps roll plays in {before:.3f} s at 24 fps; after the README's snippet in {secs:.3f} s at {scene.render.fps} fps")


def render_panel(arm, mesh, path, target):
    """A Workbench render of the posed result, labelled with the panel's values: the whole figure on the
    left, the labels on its right, both framed by an orthographic camera looking along +Y."""
    scene = bpy.context.scene
    s = arm.spinerig_bend
    s.live = True
    s.flexion, s.axial, s.lateral = target
    bpy.context.view_layer.update()
    for o in bpy.data.objects:
        if o.type == "EMPTY":
            o.hide_render = True
    arm.rotation_mode = "XYZ"
    arm.rotation_euler[2] = math.radians(-55)  # three-quarter view: the bend and the twist both show
    if mesh.parent is not arm:
        mesh.rotation_mode = "XYZ"
        mesh.rotation_euler[2] = math.radians(-55)
    bpy.context.view_layer.update()
    lo, hi = evaluated_bounds(mesh)
    size = 0.025 * (hi[2] - lo[2])  # text height: a fortieth of the figure's
    labels = [label_object(i, text, size) for i, text in enumerate(panel_lines(arm))]
    bpy.context.view_layer.update()
    left = hi[0] + 4 * size
    top = 0.5 * (lo[2] + hi[2]) + 0.5 * len(labels) * 1.7 * size
    for i, ob in enumerate(labels):
        ob.location = (left, lo[1] - 0.3, top - 1.7 * size * i)
    width = left + max(ob.dimensions.x for ob in labels) - lo[0]
    res_x, res_y = 1100, 720
    frame_w = max(width, (hi[2] - lo[2]) * res_x / res_y) * 1.08  # 4 % margin on each side
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = frame_w
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = (lo[0] + 0.5 * width, lo[1] - 4.0, 0.5 * (lo[2] + hi[2]))
    cam.rotation_euler = (math.pi / 2, 0, 0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "OBJECT"
    mesh.color = (0.8, 0.62, 0.5, 1)
    scene.render.resolution_x, scene.render.resolution_y = res_x, res_y
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    check(os.path.getsize(path) > 10000, f"rendered the posed result with the panel's values: {path}",
          f"figure {hi[0] - lo[0]:.2f} × {hi[2] - lo[2]:.2f} m in a {frame_w:.2f} m wide frame")


def evaluated_bounds(mesh):
    """World-space (min, max) corners of the deformed mesh."""
    deps = bpy.context.evaluated_depsgraph_get()
    ev = mesh.evaluated_get(deps)
    pts = [ev.matrix_world @ v.co for v in ev.to_mesh().vertices]
    ev.to_mesh_clear()
    return [min(p[k] for p in pts) for k in range(3)], [max(p[k] for p in pts) for k in range(3)]


def panel_lines(arm):
    s = arm.spinerig_bend
    rng = (s.range_from.replace("__first__", "first joint"), s.range_to.replace("__last__", "last joint"))
    return [
        "Spinerig > Bendspine (live)",
        f"rig {arm['spinerig_rig']}",
        f"target: flexion {s.flexion:.0f}°   axial {s.axial:.0f}°   lateral {s.lateral:.0f}°",
        f"range {rng[0]} .. {rng[1]}, initiator {'middle' if s.initiator == '__auto__' else s.initiator}",
        f"resistor {'none' if s.resistor == '__none__' else s.resistor}, resistance {s.resistance:.2f}",
        f"zero interpolation {'yes' if s.zero_interp else 'no'}; reached: {s.reached}",
    ]


def label_object(i, text, size):
    curve = bpy.data.curves.new(name=f"label{i}", type="FONT")
    curve.body = text
    curve.size = size
    ob = bpy.data.objects.new(f"label{i}", curve)
    ob.rotation_euler = (math.pi / 2, 0, 0)
    bpy.context.scene.collection.objects.link(ob)
    return ob


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
