"""Spinerig for Blender: import or build a spinerig torso, set it up for animators, bend it live.

Everything numeric comes from the bundled ``spinerig`` Python module (the same Rust library as the
``spinerig`` command line). Angles are degrees in the UI. Frames: spinerig's joint angles live in the glTF
frame (+Y up); Blender's armature is +Z up (C = Rx(+90°)) and each bone has its own rest orientation, so a
joint rotation q (spinerig's qy(axial)·qx(flexion)·qz(lateral)) becomes the pose rotation

    P_j = R_j⁻¹ · C · W_p · q_j · q_rest⁻¹ · W_p⁻¹ · C⁻¹ · R_j

with R_j the bone's rest matrix (armature space) and W_p the parent's glTF world rotation at rest.
"""

import json
import math
import os
import struct
import tempfile

import bpy
from bpy.app.handlers import persistent
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)
from mathutils import Matrix, Quaternion, Vector

import spinerig

C = Matrix.Rotation(math.pi / 2, 4, "X").to_quaternion()  # glTF (x, y, z) -> Blender (x, -z, y)
REGIONS = {"C": "Cervical", "T": "Thoracic", "L": "Lumbar"}
NONE = "__none__"
AUTO = "__auto__"
FIRST = "__first__"
LAST = "__last__"

# Per armature (by name): the rig, the skeleton and the per-bone conjugators, computed once.
_cache = {}


def joint_quat(f, a, l):
    """spinerig's joint rotation qy(a)·qx(f)·qz(l), degrees in, glTF frame."""
    r = math.radians
    return (Quaternion((0, 1, 0), r(a)) @ Quaternion((1, 0, 0), r(f)) @ Quaternion((0, 0, 1), r(l)))


def quat(wxyz):
    return Quaternion(wxyz)


class RigData:
    """What live posing needs for one armature: names, limits, rests, and E_j = R_j⁻¹·C·W_p."""

    def __init__(self, arm):
        spec = arm.get("spinerig_rig", "adult-average")
        self.spec = spec
        self.rig = spinerig.rig(spec)
        self.joints = [j["name"] for j in self.rig["joints"]]
        # The whole figure's chain is placed inside its body (another sacrum tilt than the bare chain's):
        # an armature with bones besides the chain is the figure's.
        extra = any(b.name not in self.joints and b.name != "sacrum" and not b.name.startswith(HELPER) for b in arm.data.bones)
        self.figure = extra
        skel = spinerig.skeleton(spec, body="figure" if extra else "torso")
        self.rest = {j["name"]: (j["rest"]["flexion"], j["rest"]["axial"], j["rest"]["lateral"]) for j in self.rig["joints"]}
        self.limits = {j["name"]: j["limits"] for j in self.rig["joints"]}
        node = {n: i for i, n in enumerate(skel["names"])}
        self.c_arm = armature_c(arm)
        self.conj = {}
        for name in self.joints:
            bone = arm.data.bones.get(name)
            if bone is None:
                continue
            parent = skel["parents"][node[name]]
            wp = quat(skel["rest_world"][parent])
            r = bone.matrix_local.to_quaternion()
            self.conj[name] = r.inverted() @ self.c_arm @ wp

    def pose_rotation(self, name, angles):
        """Blender pose rotation of joint `name` at absolute angles (f, a, l) in degrees."""
        e = self.conj[name]
        q = joint_quat(*angles) @ joint_quat(*self.rest[name]).inverted()
        return e @ q @ e.inverted()

    def joint_angles(self, name, pose_q):
        """Inverse of pose_rotation: absolute (f, a, l) of a Blender pose rotation, degrees."""
        e = self.conj[name]
        q = e.inverted() @ pose_q @ e @ joint_quat(*self.rest[name])
        return yxz(q)


def armature_c(arm):
    """glTF frame -> this armature's space: C, less the object's own world rotation (Blender's USD
    importer keeps the bones +Y up and turns the armature's parent by +90° about X instead)."""
    return arm.matrix_world.to_quaternion().inverted() @ C


def yxz(q):
    """Split a glTF-frame rotation q = qy(a)·qx(f)·qz(l) into (f, a, l) degrees."""
    m = q.to_matrix()
    f = math.asin(max(-1.0, min(1.0, -m[1][2])))
    a = math.atan2(m[0][2], m[2][2])
    l = math.atan2(m[1][0], m[1][1])
    return (math.degrees(f), math.degrees(a), math.degrees(l))


def rig_data(arm):
    key = arm.name_full
    d = _cache.get(key)
    if d is None or d.spec != arm.get("spinerig_rig", "adult-average"):
        d = RigData(arm)
        _cache[key] = d
    return d


def skinned_mesh(arm):
    for ob in bpy.data.objects:
        if ob.type == "MESH":
            for m in ob.modifiers:
                if m.type == "ARMATURE" and m.object == arm:
                    return ob
    return None


# ---------------------------------------------------------------- set-up for animators

HELPER = "MCH-"  # prefix of the hidden helper bones (non-deforming)


def helper_frame(name):
    """Helper bone carrying joint `name`'s own frame (a child of the joint's bone)."""
    return f"{HELPER}frame-{name}"


def helper_tilt(name):
    """Helper bone carrying B_j, the tilt of joint `name`'s bone off its joint's frame."""
    return f"{HELPER}tilt-{name}"


def setup_armature(context, arm, rig_spec, fps=None):
    """Connect the chain, lock locations, add limits, collections, display, drivers and the clip list."""
    arm["spinerig_rig"] = rig_spec
    data = RigData(arm)
    _cache[arm.name_full] = data
    view_layer = context.view_layer
    prev_active = view_layer.objects.active
    for ob in context.selected_objects:
        ob.select_set(False)
    view_layer.objects.active = arm
    arm.select_set(True)
    before = {b.name: b.matrix_local.to_quaternion() for b in arm.data.bones}
    bpy.ops.object.mode_set(mode="EDIT")
    connect_chain(arm, data)
    bpy.ops.object.mode_set(mode="OBJECT")
    conjugate_actions(arm, before)
    data = RigData(arm)  # rest matrices have changed
    _cache[arm.name_full] = data
    style_bones(arm, data)
    add_limits(arm, data)
    mesh = skinned_mesh(arm)
    if mesh is not None:
        add_corrective_drivers(arm, mesh, data)
    collect_clips(arm, mesh, fps)
    view_layer.objects.active = prev_active or arm
    return arm


def connect_chain(arm, data):
    """(Edit mode.) Make the vertebral chain a connected chain and add the helpers that keep its limits exact.

    Each joint bone runs from its joint to the next joint up (connected: its head is its parent's tail), X
    the flexion axis, so its rest orientation is R_j = F_j·B_j: F_j the joint's frame (C_arm·W_node(rest);
    X flexion, Y axial, Z lateral) and B_j a small tilt about X (the depth steps between the flexion axes,
    under 1° in the built-in rigs). Beside each bone, two hidden helpers hang from its parent: `MCH-frame-P`
    (the parent joint's frame F_p, posed: G = that joint's frame now) and `MCH-tilt-J` (G·B_j). The sacrum
    keeps its own frame (unconnected root), so it is the frame of the bottom joint's parent."""
    skel = spinerig.skeleton(data.spec, body="figure" if data.figure else "torso")
    node = {n: i for i, n in enumerate(skel["names"])}
    eb = arm.data.edit_bones
    names = [n for n in data.joints if eb.get(n) is not None and n in node]
    frame = {n: (data.c_arm @ quat(skel["rest_world"][node[n]])).to_matrix() for n in ["sacrum"] + names if n in node}
    heads = {b.name: b.head.copy() for b in eb}
    for b in [b for b in eb if b.name.startswith(HELPER)]:
        eb.remove(b)
    for name in ["sacrum"] + names:
        b = eb.get(name)
        if b is None or name not in frame:
            continue
        b.use_connect = False
        kids = [c for c in b.children if c.name in names]
        f = frame[name]
        if len(kids) == 1 and name != "sacrum":
            y = (heads[kids[0].name] - heads[name]).normalized()
            x = f.col[0] - f.col[0].dot(y) * y
            x.normalize()
            rot = Matrix((x, y, x.cross(y))).transposed()
        else:
            rot = f
        length = (heads[kids[0].name] - heads[name]).length if len(kids) == 1 else b.length
        m = rot.to_4x4()
        m.translation = heads[name]
        b.matrix = m
        b.length = max(length, 1e-4)
    for name in names:
        b = eb[name]
        parent = b.parent
        if parent is None or parent.name not in frame:
            continue
        if parent.name != "sacrum":
            b.use_connect = True
            fb = eb.get(helper_frame(parent.name)) or new_helper(eb, helper_frame(parent.name), parent, frame[parent.name], heads[parent.name], parent.length)
        else:
            fb = parent
        # B_j = F_j⁻¹·R_j; the tilt helper's rest is F_p·B_j (F_p = its frame bone's rest, as stored).
        tilt = frame[name].inverted() @ b.matrix.to_3x3()
        new_helper(eb, helper_tilt(name), parent, fb.matrix.to_3x3() @ tilt, heads[name], b.length)


def new_helper(eb, name, parent, rot, head, length):
    """A non-deforming helper edit bone at `head` with rest rotation `rot` (armature space)."""
    h = eb.new(name)
    m = rot.to_4x4()
    m.translation = head
    h.matrix = m
    h.length = max(0.5 * length, 1e-4)
    h.matrix = m
    h.parent = parent
    h.use_connect = False
    h.use_deform = False
    return h


def style_bones(arm, data):
    """Bone collections per spine region (helpers in a hidden one), octahedral display, locked locations."""
    adata = arm.data
    adata.display_type = "OCTAHEDRAL"
    arm.show_in_front = True
    for name in ["sacrum"] + data.joints:
        region = "Root" if name == "sacrum" else REGIONS.get(name[0], "Spine")
        c = adata.collections.get(region) or adata.collections.new(region)
        bone = adata.bones.get(name)
        if bone is not None:
            c.assign(bone)
    helpers = [b for b in adata.bones if b.name.startswith(HELPER)]
    if helpers:
        c = adata.collections.get("Helpers") or adata.collections.new("Helpers")
        c.is_visible = False
        for b in helpers:
            c.assign(b)
            b.hide = True
    for pb in arm.pose.bones:
        pb.custom_shape = None
        pb.lock_location = (True, True, True)
        pb.lock_scale = (True, True, True)
        if pb.name == "sacrum" or pb.name.startswith(HELPER):
            pb.lock_rotation = (True, True, True)
            pb.lock_rotation_w = True
            pb.lock_rotations_4d = True
    for ob in list(bpy.data.objects):
        if ob.type == "MESH" and ob.name.startswith("Icosphere") and not ob.users_collection:
            bpy.data.objects.remove(ob)


def add_limits(arm, data):
    """Per joint bone: Copy Rotation (·B_j⁻¹), Limit Rotation, Copy Rotation (·B_j), all exact.

    The bone's world matrix is M = G·q_j·B_j (G its parent joint's frame now, q_j the joint's rotation
    qy·qx·qz). Copy Rotation "After Original" in world space right-multiplies by the target's rotation in
    the constraint's custom space: the parent's frame helper seen from the tilt helper is B_j⁻¹, so the
    bone becomes G·q_j; Limit Rotation in the frame helper's space sees q_j itself, whose Euler ZXY is
    exactly (flexion, axial, lateral), and clamps it to the absolute limits; the tilt helper seen from the
    frame helper (B_j) puts the tilt back. Unclamped poses pass unchanged."""
    for name in data.joints:
        pb = arm.pose.bones.get(name)
        tilt = arm.pose.bones.get(helper_tilt(name))
        if pb is None or pb.parent is None or tilt is None:
            continue
        space = pb.parent.name if pb.parent.name == "sacrum" else helper_frame(pb.parent.name)
        for c in [c for c in pb.constraints if c.name.startswith("spinerig")]:
            pb.constraints.remove(c)
        copy_rotation(pb, "spinerig untilt", arm, target=space, space=tilt.name)
        con = pb.constraints.new("LIMIT_ROTATION")
        con.name = "spinerig limits"
        con.owner_space = "CUSTOM"
        con.space_object = arm
        con.space_subtarget = space
        con.euler_order = "ZXY"  # = spinerig's qy·qx·qz (Blender names the order of application)
        box = constraint_box(data, name)
        for axis, k in (("x", 0), ("y", 1), ("z", 2)):
            setattr(con, f"use_limit_{axis}", True)
            setattr(con, f"min_{axis}", box[k][0])
            setattr(con, f"max_{axis}", box[k][1])
        copy_rotation(pb, "spinerig tilt", arm, target=tilt.name, space=space)
        lim, rest = data.limits[name], data.rest[name]
        pb["limits_from_rest"] = {d: [lim[d][0] - rest[k], lim[d][1] - rest[k]] for k, d in enumerate(("flexion", "axial", "lateral"))}


def copy_rotation(pb, label, arm, target, space):
    """Copy Rotation "After Original" in world space of bone `target`'s rotation seen from bone `space`."""
    con = pb.constraints.new("COPY_ROTATION")
    con.name = label
    con.target = arm
    con.subtarget = target
    con.target_space = "CUSTOM"
    con.owner_space = "WORLD"
    con.space_object = arm
    con.space_subtarget = space
    con.mix_mode = "AFTER"
    con.euler_order = "ZXY"
    return con


def conjugate_actions(arm, before):
    """Keep every action's pose rotations meaning the same deformation after bones' rest orientations
    changed from `before` (quaternions per bone name): P' = D⁻¹·P·D, D = R_before⁻¹·R_now."""
    d = {}
    for b in arm.data.bones:
        q0 = before.get(b.name)
        if q0 is None:
            continue
        dq = q0.inverted() @ b.matrix_local.to_quaternion()
        if abs(abs(dq.w) - 1.0) > 1e-9:
            d[b.name] = dq
    if not d:
        return
    for act in bpy.data.actions:
        for slot in act.slots:
            if slot.target_id_type != "OBJECT":
                continue
            curves = {}
            for fc in channel_fcurves(act, slot):
                if fc.data_path.endswith("].rotation_quaternion"):
                    name = fc.data_path.split('"')[1]
                    if name in d:
                        curves.setdefault(name, [None] * 4)[fc.array_index] = fc
            for name, fcs in curves.items():
                if any(f is None for f in fcs) or len({len(f.keyframe_points) for f in fcs}) != 1:
                    continue
                dq, dqi = d[name], d[name].inverted()
                for k in range(len(fcs[0].keyframe_points)):
                    q = Quaternion([fcs[c].keyframe_points[k].co[1] for c in range(4)])
                    q2 = dqi @ q @ dq
                    for c in range(4):
                        fcs[c].keyframe_points[k].co[1] = q2[c]
                for f in fcs:
                    f.update()


def constraint_box(data, name):
    """The Limit Rotation box of joint `name` (radians; Euler ZXY in its parent joint's frame, where the
    untilted bone's rotation is the joint's absolute qy·qx·qz): its limits, flexion on X, axial on Y,
    lateral on Z."""
    lim = data.limits[name]
    return [tuple(math.radians(v) for v in lim[d]) for d in ("flexion", "axial", "lateral")]


def add_corrective_drivers(arm, mesh, data):
    """Drive flex_<J>/ext_<J> from joint J's flexion beyond rest (the bone's local X rotation, ZXY),
    as spinerig computes the weights: w_flex = max(0, Δf)/(max − rest), w_ext = max(0, −Δf)/(rest − min)."""
    keys = mesh.data.shape_keys
    if keys is None:
        return 0
    count = 0
    for name in data.joints:
        lo, hi = data.limits[name]["flexion"]
        f0 = data.rest[name][0]
        for shape, span, sign in ((f"flex_{name}", hi - f0, 1.0), (f"ext_{name}", f0 - lo, -1.0)):
            kb = keys.key_blocks.get(shape)
            if kb is None:
                continue
            kb.driver_remove("value")
            fc = kb.driver_add("value")
            drv = fc.driver
            drv.type = "SCRIPTED"
            v = drv.variables.new()
            v.name = "f"
            v.type = "TRANSFORMS"
            t = v.targets[0]
            t.id = arm
            t.bone_target = name
            t.transform_type = "ROT_X"
            t.rotation_mode = "ZXY"
            t.transform_space = "LOCAL_SPACE"
            if span <= 0:
                drv.expression = "0.0"
            else:
                k = 1.0 / math.radians(span)
                drv.expression = f"min(1.0, max(0.0, {sign} * f * {k!r}))"
            for m in list(fc.modifiers):
                fc.modifiers.remove(m)
            count += 1
    return count


def collect_clips(arm, mesh, fps=None):
    """Fill the armature's clip list from the actions that animate it (one per clip)."""
    clips = arm.spinerig_clips
    clips.clear()
    for act in bpy.data.actions:
        obj_slot = next((s for s in act.slots if s.target_id_type == "OBJECT"), None)
        if obj_slot is None:
            continue
        if not any('pose.bones["' in fc.data_path for fc in channel_fcurves(act, obj_slot)):
            continue
        item = clips.add()
        item.name = act.name
        item.action = act
        item.fps = fps or act.get("spinerig_fps", 0) or bpy.context.scene.render.fps
    if len(clips):
        arm.spinerig_clip_index = 0


def channel_fcurves(action, slot):
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                yield from bag.fcurves


def use_clip(arm, item, scene):
    """Put one clip on the armature and on the shape keys together, and the scene's fps and range."""
    act = item.action
    if act is None:
        return
    ad = arm.animation_data or arm.animation_data_create()
    ad.action = act
    slot = next((s for s in act.slots if s.target_id_type == "OBJECT"), None)
    if slot is not None:
        ad.action_slot = slot
    mesh = skinned_mesh(arm)
    keys = mesh.data.shape_keys if mesh is not None else None
    if keys is not None:
        kslot = next((s for s in act.slots if s.target_id_type == "KEY"), None)
        kad = keys.animation_data or keys.animation_data_create()
        if kslot is not None:
            kad.action = act
            kad.action_slot = kslot
        else:
            kad.action = None
    if item.fps:
        scene.render.fps = int(item.fps)
        scene.render.fps_base = 1.0
    lo, hi = act.frame_range
    scene.frame_start = int(math.floor(lo + 1e-6))
    scene.frame_end = int(math.ceil(hi - 1e-6))
    arm["_spinerig_synced"] = act.name


def _clip_index_update(self, context):
    if 0 <= self.spinerig_clip_index < len(self.spinerig_clips):
        use_clip(self, self.spinerig_clips[self.spinerig_clip_index], context.scene)


# ---------------------------------------------------------------- live Bendspine

def joint_items(self, context):
    ob = self.id_data
    names = rig_data(ob).joints if ob and ob.type == "ARMATURE" and "spinerig_rig" in ob else []
    return [(n, n, f"joint {i}") for i, n in enumerate(names)]


def joint_items_first(self, context):
    return [(FIRST, "First joint", "the top joint")] + joint_items(self, context)


def joint_items_last(self, context):
    return [(LAST, "Last joint", "the bottom joint")] + joint_items(self, context)


def joint_items_auto(self, context):
    return [(AUTO, "Middle", "the middle of the range")] + joint_items(self, context)


def joint_items_none(self, context):
    return [(NONE, "None", "no resistor")] + joint_items(self, context)


def bend_now(arm):
    """Solve the panel's bend with spinerig and pose the bones; returns the bend mapping."""
    s = arm.spinerig_bend
    data = rig_data(arm)
    kw = {}
    if s.range_from in data.joints:
        kw["from_"] = s.range_from
    if s.range_to in data.joints:
        kw["to"] = s.range_to
    if s.initiator not in ("", AUTO):
        kw["initiator"] = s.initiator
    if s.resistor not in ("", NONE):
        kw["resistor"] = s.resistor
        kw["resistance"] = s.resistance
    r = spinerig.bend((s.flexion, s.axial, s.lateral), data.spec, zero_interp=s.zero_interp, **kw)
    for j in r["joints"]:
        pb = arm.pose.bones.get(j["name"])
        if pb is None:
            continue
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = data.pose_rotation(j["name"], (j["flexion"], j["axial"], j["lateral"]))
    s.reached = ", ".join(d for d in ("flexion", "axial", "lateral") if not r["reached"][d]) or "all"
    set_relax_shapes(arm, r, data)
    return r


def set_relax_shapes(arm, pose, data):
    """Set the relax shapes (relax_<F>_<A>_<L>: pose-space correctives of the strong twists) of the
    armature's mesh to spinerig's weights at `pose`. They follow the whole pose's sums, which no
    per-bone driver sees, so the live bend sets them; a pose made by hand leaves them as they are."""
    mesh = skinned_mesh(arm)
    keys = mesh.data.shape_keys if mesh is not None else None
    if keys is None:
        return
    names = [kb.name for kb in keys.key_blocks if kb.name.startswith("relax_")]
    if names:
        w = spinerig.corrective_weights(pose, data.spec, shapes=names)
        for n in names:
            keys.key_blocks[n].value = w[n]


def _bend_update(self, context):
    arm = self.id_data
    if self.live and arm is not None and arm.type == "ARMATURE":
        try:
            bend_now(arm)
            self.error = ""
        except spinerig.Error as e:
            self.error = str(e)


class SpinerigBendSettings(bpy.types.PropertyGroup):
    live: BoolProperty(name="Live", default=True, description="Pose the spine on every change")
    flexion: FloatProperty(name="Flexion", default=0.0, soft_min=-90, soft_max=120, update=_bend_update,
                           description="Target: sum of all joints' flexion, degrees (positive bends forward)")
    axial: FloatProperty(name="Axial", default=0.0, soft_min=-110, soft_max=110, update=_bend_update,
                         description="Target: sum of all joints' axial rotation, degrees")
    lateral: FloatProperty(name="Lateral", default=0.0, soft_min=-120, soft_max=120, update=_bend_update,
                           description="Target: sum of all joints' lateral bending, degrees")
    range_from: EnumProperty(name="From", items=joint_items_first, update=_bend_update, description="One end of the active range")
    range_to: EnumProperty(name="To", items=joint_items_last, update=_bend_update, description="The other end of the active range")
    initiator: EnumProperty(name="Initiator", items=joint_items_auto, update=_bend_update, description="Joint where the movement begins")
    resistor: EnumProperty(name="Resistor", items=joint_items_none, update=_bend_update, description="Joint that resists the movement")
    resistance: FloatProperty(name="Resistance", default=0.0, min=0.0, max=1.0, update=_bend_update,
                              description="Degree of resistance, 0 to 1")
    zero_interp: BoolProperty(name="Zero interpolation", default=True, update=_bend_update,
                              description="Interpolate through the rest position (off: between the limits only)")
    reached: StringProperty(name="Reached", default="")
    error: StringProperty(name="Error", default="")


class SpinerigClip(bpy.types.PropertyGroup):
    action: PointerProperty(type=bpy.types.Action)
    fps: IntProperty(name="fps", default=0)


# ---------------------------------------------------------------- operators

def gltf_header(path):
    """The JSON chunk of a .glb (or the .gltf text)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] == b"glTF":
        n = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20:20 + n])
    return json.loads(data)


def usd_fps(path):
    """timeCodesPerSecond of a .usda (text), or None."""
    with open(path, encoding="utf-8", errors="replace") as f:
        head = f.read(4096)
    for line in head.splitlines():
        line = line.strip()
        if line.startswith("timeCodesPerSecond"):
            return float(line.split("=")[1])
    return None


def usd_clip_names(path):
    """The SkelAnimation prims of a spinerig .usda, in file order (the first is the bound one)."""
    names = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if line.startswith('def SkelAnimation "'):
                names.append(line.split('"')[1])
    return names


def import_other_usd_clips(path, before):
    """Blender's USD importer reads only the bound SkelAnimation: import every other clip through a
    temporary layer that sublayers the file and rebinds the skeleton (the README's layer), keep the
    armature action it makes (renamed after the clip) and delete the extra objects. The shape keys need
    no action of their own: the corrective drivers follow the bones."""
    names = usd_clip_names(path)
    tcps = usd_fps(path) or 24
    imported = {o for o in bpy.data.objects if o not in before}
    root = next((o for o in imported if "spinerig:rig" in o), None)
    for name in names[1:]:
        with tempfile.TemporaryDirectory(prefix="spinerig-") as tmp:
            layer = os.path.join(tmp, f"{name}.usda")
            with open(layer, "w", encoding="utf-8") as f:
                # Same time codes per second as the file, or composition rescales its samples.
                f.write(f"#usda 1.0\n(\n    timeCodesPerSecond = {tcps}\n    framesPerSecond = {tcps}\n"
                        "    subLayers = [@" + os.path.abspath(path) + "@]\n)\n\n"
                        'over "spinerig"\n{\n    over "skeleton"\n    {\n'
                        f"        rel skel:animationSource = </spinerig/skeleton/{name}>\n    }}\n}}\n")
            old_objects = set(bpy.data.objects)
            old_actions = set(bpy.data.actions)
            bpy.ops.wm.usd_import(filepath=layer, set_frame_range=False, import_blendshapes=False)
            extra = [o for o in bpy.data.objects if o not in old_objects]
            for act in [a for a in bpy.data.actions if a not in old_actions]:
                if any(s.target_id_type == "OBJECT" for s in act.slots):
                    act.name = name
                    act.use_fake_user = True
                    act["spinerig_usd_clip"] = name
                else:
                    bpy.data.actions.remove(act)
            for o in extra:
                data = o.data
                bpy.data.objects.remove(o)
                if data is not None and data.users == 0:
                    if isinstance(data, bpy.types.Armature):
                        bpy.data.armatures.remove(data)
                    elif isinstance(data, bpy.types.Mesh):
                        bpy.data.meshes.remove(data)
    if root is not None:
        root["_spinerig_fps_applied"] = True


def import_asset(context, path):
    """Import a spinerig .glb/.gltf/.usda with Blender's importer and set it up; returns the armature."""
    ext = os.path.splitext(path)[1].lower()
    scene = context.scene
    before = set(bpy.data.objects)
    rig_spec = "adult-average"
    fps = None
    if ext in (".glb", ".gltf"):
        doc = gltf_header(path)
        extras = (doc.get("scenes") or [{}])[0].get("extras") or {}
        rig_spec = extras.get("rig", rig_spec)
        anims = doc.get("animations") or []
        if anims:
            fps = ((anims[0].get("extras") or {}).get("spinerig") or {}).get("fps")
        if fps:
            # glTF keys are seconds; Blender places them at seconds × scene fps, so whole frames need this first.
            scene.render.fps, scene.render.fps_base = int(fps), 1.0
        # Merged at the UV seams (each seam point is stored twice, as glTF must): otherwise Blender shades
        # each UV island apart once the body bends, and a line shows along every seam.
        bpy.ops.import_scene.gltf(filepath=path, merge_vertices=True)
    elif ext == ".usda":
        fps = usd_fps(path)
        with open(path, encoding="utf-8") as f:
            for line in f:
                if "spinerig:rig" in line:
                    rig_spec = line.split("=", 1)[1].strip().strip('"')
                    break
        bpy.ops.wm.usd_import(filepath=path)
        if fps:
            scene.render.fps, scene.render.fps_base = int(round(fps)), 1.0
        import_other_usd_clips(path, before)
    else:
        raise ValueError(f"{path}: not a .glb, .gltf or .usda file")
    new = [o for o in bpy.data.objects if o not in before]
    arms = [o for o in new if o.type == "ARMATURE"]
    if not arms:
        raise ValueError(f"{path}: the import made no armature")
    arm = arms[0]
    for act in bpy.data.actions:
        if fps and "spinerig_fps" not in act:
            act["spinerig_fps"] = int(round(fps))
    if rig_spec not in spinerig.BUILTIN_RIGS and not os.path.exists(rig_spec):
        rig_spec = "adult-average"
    setup_armature(context, arm, rig_spec, int(round(fps)) if fps else None)
    if len(arm.spinerig_clips):
        use_clip(arm, arm.spinerig_clips[0], scene)
    return arm


class SPINERIG_OT_import(bpy.types.Operator):
    """Import a spinerig .glb/.gltf/.usda and set it up for animators"""
    bl_idname = "spinerig.import_asset"
    bl_label = "Import spinerig asset"
    bl_options = {"REGISTER", "UNDO"}
    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.glb;*.gltf;*.usda", options={"HIDDEN"})

    def execute(self, context):
        try:
            import_asset(context, bpy.path.abspath(self.filepath))
        except (ValueError, RuntimeError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


def rig_items(self, context):
    return [(r, r, f"built-in rig {r}") for r in spinerig.BUILTIN_RIGS]


class SPINERIG_OT_build(bpy.types.Operator):
    """Build a spinerig torso in place from a built-in rig, with the built-in clips"""
    bl_idname = "spinerig.build"
    bl_label = "Build spinerig torso"
    bl_options = {"REGISTER", "UNDO"}
    rig: EnumProperty(name="Rig", items=rig_items)
    skin: EnumProperty(name="Skin", items=[("smooth", "Smooth", ""), ("slices", "Slices", "")])
    fps: IntProperty(name="fps", default=30, min=1, max=1000)

    def execute(self, context):
        out = os.path.join(tempfile.mkdtemp(prefix="spinerig-"), f"{self.rig}.glb")
        try:
            spinerig.bake(list(spinerig.BUILTIN_CLIPS), out, rig=self.rig, fps=self.fps, skin=self.skin)
            import_asset(context, out)
        except (spinerig.Error, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        return {"FINISHED"}


def active_spinerig(context):
    ob = context.active_object
    return ob if ob is not None and ob.type == "ARMATURE" and "spinerig_rig" in ob else None


class SPINERIG_OT_key(bpy.types.Operator):
    """Insert rotation keys on every spine bone at the current frame"""
    bl_idname = "spinerig.key"
    bl_label = "Key"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_spinerig(context) is not None

    def execute(self, context):
        arm = active_spinerig(context)
        frame = context.scene.frame_current
        n = 0
        for name in rig_data(arm).joints:
            pb = arm.pose.bones.get(name)
            if pb is not None:
                pb.keyframe_insert("rotation_quaternion", frame=frame, group=name)
                n += 1
        self.report({"INFO"}, f"keyed {n} bones at frame {frame}")
        return {"FINISHED"}


def clip_items(self, context):
    return [(c, c, f"built-in clip {c}") for c in spinerig.BUILTIN_CLIPS] + [("FILE", "File…", "a clip file")]


def bake_clip(context, arm, clip, fps=None):
    """Play a clip with spinerig and key it onto the armature as a new action (one key per frame)."""
    data = rig_data(arm)
    scene = context.scene
    fps = fps or scene.render.fps
    p = spinerig.play(clip, data.spec, fps=fps)
    act = bpy.data.actions.new(p["name"])
    act["spinerig_fps"] = fps
    ad = arm.animation_data or arm.animation_data_create()
    ad.action = act
    slot = ad.action_slot
    frames = len(p["frames"])
    for j, name in enumerate(p["joints"]):
        if name not in data.conj:
            continue
        qs = [data.pose_rotation(name, fr[j]) for fr in p["frames"]]
        path = f'pose.bones["{name}"].rotation_quaternion'
        for c in range(4):
            fc = act.fcurve_ensure_for_datablock(arm, path, index=c, group_name=name)
            fc.keyframe_points.add(frames)
            co = []
            prev = None
            for k, q in enumerate(qs):
                co += [float(k), q[c]]
            fc.keyframe_points.foreach_set("co", co)
            for kp in fc.keyframe_points:
                kp.interpolation = "LINEAR"
            fc.update()
    # Quaternion sign continuity per bone (as the glTF writer keeps it).
    for name in p["joints"]:
        path = f'pose.bones["{name}"].rotation_quaternion'
        fcs = [f for f in channel_fcurves(act, slot or act.slots[0]) if f.data_path == path]
        if len(fcs) != 4:
            continue
        fcs.sort(key=lambda f: f.array_index)
        vals = [[kp.co[1] for kp in f.keyframe_points] for f in fcs]
        for k in range(1, frames):
            if sum(vals[c][k] * vals[c][k - 1] for c in range(4)) < 0:
                for c in range(4):
                    vals[c][k] = -vals[c][k]
        for c in range(4):
            for k, kp in enumerate(fcs[c].keyframe_points):
                kp.co[1] = vals[c][k]
            fcs[c].update()
    item = arm.spinerig_clips.add()
    item.name = act.name
    item.action = act
    item.fps = fps
    arm.spinerig_clip_index = len(arm.spinerig_clips) - 1
    return act


class SPINERIG_OT_bake_clip(bpy.types.Operator):
    """Bake a clip (built-in or a clip file) onto the armature as a new action"""
    bl_idname = "spinerig.bake_clip"
    bl_label = "Bake clip"
    bl_options = {"REGISTER", "UNDO"}
    clip: EnumProperty(name="Clip", items=clip_items)
    filepath: StringProperty(name="Clip file", subtype="FILE_PATH")

    @classmethod
    def poll(cls, context):
        return active_spinerig(context) is not None

    def execute(self, context):
        arm = active_spinerig(context)
        spec = bpy.path.abspath(self.filepath) if self.clip == "FILE" else self.clip
        try:
            act = bake_clip(context, arm, spec)
        except spinerig.Error as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"baked {act.name}: {int(act.frame_range[1]) + 1} frames")
        return {"FINISHED"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)


# ---------------------------------------------------------------- UI

class SPINERIG_UL_clips(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        act = item.action
        secs = ((act.frame_range[1] - act.frame_range[0]) / item.fps) if act and item.fps else 0
        layout.label(text=item.name, icon="ACTION")
        layout.label(text=f"{secs:.2f} s @ {item.fps} fps")


class SPINERIG_PT_panel(bpy.types.Panel):
    bl_label = "Bendspine"
    bl_idname = "SPINERIG_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Spinerig"

    def draw(self, context):
        layout = self.layout
        arm = active_spinerig(context)
        row = layout.row(align=True)
        row.operator("spinerig.import_asset", text="Import", icon="IMPORT")
        row.operator("spinerig.build", text="Build", icon="ARMATURE_DATA")
        if arm is None:
            layout.label(text="Select a spinerig armature")
            return
        s = arm.spinerig_bend
        layout.label(text=f"Rig: {arm['spinerig_rig']}")
        col = layout.column(align=True)
        col.label(text="Target (sum over joints, °)")
        col.prop(s, "flexion")
        col.prop(s, "axial")
        col.prop(s, "lateral")
        col = layout.column(align=True)
        col.prop(s, "range_from")
        col.prop(s, "range_to")
        col.prop(s, "initiator")
        col.prop(s, "resistor")
        col.prop(s, "resistance", slider=True)
        layout.prop(s, "zero_interp")
        layout.prop(s, "live")
        if s.error:
            layout.label(text=s.error, icon="ERROR")
        elif s.reached:
            layout.label(text=f"Reached: {s.reached}")
        row = layout.row(align=True)
        row.operator("spinerig.key", icon="KEY_HLT")
        row.operator("spinerig.bake_clip", icon="ACTION")
        layout.label(text="Clips")
        layout.template_list("SPINERIG_UL_clips", "", arm, "spinerig_clips", arm, "spinerig_clip_index", rows=3)


def menu_import(self, context):
    self.layout.operator(SPINERIG_OT_import.bl_idname, text="spinerig (.glb/.usda)")


# ---------------------------------------------------------------- keeping plain imports right

@persistent
def sync_shape_key_actions(scene, depsgraph=None):
    """When an armature's action changes (e.g. picked in the Action Editor) and that action has a
    shape-key slot (glTF imports: one action per clip, an OBJECT and a KEY slot), put the same action on
    the skinned mesh's shape keys, so the correctives play the same clip."""
    apply_usd_fps(scene)
    for arm in scene.objects:
        if arm.type != "ARMATURE" or arm.animation_data is None:
            continue
        act = arm.animation_data.action
        if act is None or arm.get("_spinerig_synced") == act.name:
            continue
        kslot = next((s for s in act.slots if s.target_id_type == "KEY"), None)
        mesh = skinned_mesh(arm)
        arm["_spinerig_synced"] = act.name
        if kslot is None or mesh is None or mesh.data.shape_keys is None:
            continue
        kad = mesh.data.shape_keys.animation_data or mesh.data.shape_keys.animation_data_create()
        if kad.action != act:
            kad.action = act
        kad.action_slot = kslot


class SpinerigUSDHook(bpy.types.USDHook):
    """File › Import › USD of a spinerig stage: set the scene's fps to the stage's timeCodesPerSecond
    (Blender's USD importer reads time codes as frames and keeps the scene's fps)."""
    bl_idname = "spinerig_usd_fps"
    bl_label = "spinerig: scene fps from the stage"

    @staticmethod
    def on_import(import_context):
        # The SkelRoot's `spinerig:fps` (= timeCodesPerSecond) arrives as a custom property of its empty;
        # reading it there also works where the stage object cannot cross into Python.
        return apply_usd_fps(bpy.context.scene)


def apply_usd_fps(scene):
    """Set the scene's fps from a freshly imported spinerig USD stage (its SkelRoot empty carries
    `spinerig:fps`); each stage once. Returns True when it changed the scene."""
    done = False
    for ob in scene.objects:
        fps = ob.get("spinerig:fps")
        if fps is None or ob.get("_spinerig_fps_applied"):
            continue
        ob["_spinerig_fps_applied"] = True
        if fps > 0:
            scene.render.fps, scene.render.fps_base = int(round(fps)), float(round(fps) / fps)
            done = True
    return done


CLASSES = (SpinerigBendSettings, SpinerigClip, SPINERIG_OT_import, SPINERIG_OT_build, SPINERIG_OT_key,
           SPINERIG_OT_bake_clip, SPINERIG_UL_clips, SPINERIG_PT_panel, SpinerigUSDHook)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Object.spinerig_bend = PointerProperty(type=SpinerigBendSettings)
    bpy.types.Object.spinerig_clips = CollectionProperty(type=SpinerigClip)
    bpy.types.Object.spinerig_clip_index = IntProperty(name="Clip", default=0, update=_clip_index_update)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    if sync_shape_key_actions not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(sync_shape_key_actions)
        bpy.app.handlers.frame_change_pre.append(sync_shape_key_actions)


def unregister():
    for h in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.frame_change_pre):
        if sync_shape_key_actions in h:
            h.remove(sync_shape_key_actions)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    del bpy.types.Object.spinerig_clip_index
    del bpy.types.Object.spinerig_clips
    del bpy.types.Object.spinerig_bend
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
    _cache.clear()
