#!/usr/bin/env python3
"""Checks USD stages with usd-core (run with "$SPINERIG_PYTHON", see scripts/env.sh).

    check_usd.py FILE.usda...                    spinerig's own stages
    check_usd.py --pair BLENDER.usd SPINERIG.usda ...
                                                 stages Blender exported after importing spinerig's
                                                 glTF, against spinerig's .usda of the same asset

Spinerig stage checks (one line each): it opens; the documented stage metadata; UsdValidation (every
registered validator) reports no error; UsdSkel.Cache finds one skeleton binding with the bound
SkelAnimation and the skinned torso mesh; the joints are `sacrum`, `sacrum/L5_S1`, ... (top joint
last); translations, rotations and scales are authored and restTransforms covers every joint; at every
time code the joint rotations, split by the documented YXZ order (q = qy(axial)·qx(flexion)·qz(lateral))
and summed per DOF, equal `spinerig:target` within 0.01 degree, both from the raw `rotations` samples
and from SkeletonQuery.ComputeJointLocalTransforms; ComputeSkinnedPoints deforms the mesh.

Blend shapes (the corrective morphs of the smooth torso, when the mesh has skel:blendShapes): every
SkelAnimation's `blendShapes` are the mesh's, in the same order; `blendShapeWeights` is sampled at exactly
the rotations' time codes; every BlendShape has one offset per point index, all indices on the mesh;
at every time code the weights UsdSkel resolves for the mesh (AnimQuery.ComputeBlendShapeWeights through
the SkinningQuery's blend-shape mapper) are the ones spinerig wrote, in [0, 1], and follow the joint's
flexion beyond its rest (restTransforms): `flex_J` > 0 only when J is flexed past rest, `ext_J` only when
extended, each proportional to the angle beyond rest with one constant per shape (w = (f − rest)/range,
the range being the rig's limit, which the stage does not carry) until it saturates at 1.
Volume: at every time code the mesh is deformed the UsdSkel way, blend shapes first
(BlendShapeQuery.ComputeSubShapeWeights + ComputeDeformedPoints in bind space), then
ComputeSkinnedPoints; its enclosed volume (open boundary loops capped by fans, as for the slices skin)
stays within ±5 % of the bind mesh's. The volume without the blend shapes is printed beside it.

Round-trip checks (--pair): Blender's importer turns glTF's +Y-up into Blender's +Z-up, a rotation
C = Rx(+90°) (glTF (x, y, z) → Blender (x, −z, y)), and re-orients every bone (BLENDER heuristic) by an
unknown constant rotation B_j, so Blender's joint frames are F_j(t) = C · W_j(t) · B_j, where W_j(t) is the
glTF world rotation of joint j. Blender's USD stage keeps Z up (upAxis = "Z", nothing converts it back;
if a stage says "Y", C = identity). B_j cancels against the rest pose:
    W_j(t) = C⁻¹ · F_j(t) · F_j(rest)⁻¹ · C · W_j(rest),
with F from Blender's skeleton (ComputeJointSkelTransforms at t, the bindTransforms at rest, both
times the skeleton prim's local-to-world transform) and W_j(rest) = spinerig's bindTransforms. The
glTF-space local rotation is then W_parent(t)⁻¹ · W_j(t), split by YXZ and compared joint by joint with
spinerig's own angles at the same time (≤ 0.05°) and summed against `spinerig:target` (≤ 0.05°).
The documented C is itself checked: C · (spinerig's rest joint positions) = Blender's within 0.1 mm.
Blend shapes after the round trip: see check_pair_blendshapes.

Prints one line per check and `N passed, M failed`; exits 1 on any failure (a missing usd-core too).
"""

import argparse
import math
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from checklib import boundary_loops, check, finish, quat_to_mat, relax_example, relax_weights, rot, self_test, volume, weld, yxz_angles  # noqa: E402

TOL_SUM = 0.01  # degrees, spinerig's own stages
TOL_ROUNDTRIP = 0.05  # degrees, after Blender
TOL_POS = 1e-4  # metres
TOL_VOLUME = 0.05  # relative
TOL_WEIGHT = 1e-4  # blend-shape weights (written with 6 decimals)
JOINT = re.compile(r"[CTLS]\d+_[CTLS]\d+")  # a vertebral joint's name; other joints are the figure's bones


def is_joint(path):
    """Whether a joint path (or name) ends in a vertebral joint (not `sacrum`, not a limb, neck or head bone)."""
    return bool(JOINT.fullmatch(str(path).split("/")[-1]))

try:
    import numpy as np
    from pxr import Gf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt
except ImportError as e:  # a set-up failure, never a skip
    check(False, "import usd-core (pxr) and numpy", f"{e}; run `source scripts/env.sh` and use $SPINERIG_PYTHON")
    finish()


# ---- rotation maths (column-vector convention, as glTF/glam) ----

def gf_rot(m):
    """Column-convention 3×3 rotation of a Gf.Matrix4d (USD row vectors: its upper 3×3 transposed),
    orthonormalised (Blender's matrices may carry scale)."""
    a = np.array([[m[i][j] for j in range(3)] for i in range(3)]).T
    u, _, vt = np.linalg.svd(a)
    return u @ vt


def gf_pos(m):
    return np.array([m[3][0], m[3][1], m[3][2]])


# ---- stage helpers ----

def validate(stage):
    """Errors (and the number of warnings) from every registered UsdValidation validator."""
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    errs = ctx.Validate(stage)
    bad = [e for e in errs if e.GetType() == UsdValidation.ValidationErrorType.Error]
    warn = [e for e in errs if e.GetType() == UsdValidation.ValidationErrorType.Warn]
    return bad, warn


def skel_binding(stage):
    """(binding, skeleton query, cache) of the single skeleton under the stage's SkelRoots."""
    cache = UsdSkel.Cache()
    bindings = []
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            root = UsdSkel.Root(prim)
            cache.Populate(root, Usd.TraverseInstanceProxies())
            bindings += cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
    return bindings, cache


def time_codes(attr):
    """Time samples of an attribute, or [Default] for an unsampled one."""
    s = attr.GetTimeSamples()
    return [Usd.TimeCode(t) for t in s] if s else [Usd.TimeCode.Default()]


def spinerig_reference(stage):
    """From a spinerig stage: joint names (leaf), world rest rotations and positions, per-time angles
    of every joint and the targets: {name: (R_rest, p_rest)}, {t: {name: angles}}, {t: target}."""
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    joints = [str(j) for j in skel.GetJointsAttr().Get()]
    binds = skel.GetBindTransformsAttr().Get()
    rest = {j.split("/")[-1]: (gf_rot(m), gf_pos(m)) for j, m in zip(joints, binds)}
    anim = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()[0]
    anim = UsdSkel.Animation(stage.GetPrimAtPath(anim))
    ajoints = [str(j).split("/")[-1] for j in anim.GetJointsAttr().Get()]
    angles, targets = {}, {}
    target_attr = anim.GetPrim().GetAttribute("spinerig:target")
    for tc in time_codes(anim.GetRotationsAttr()):
        rots = anim.GetRotationsAttr().Get(tc)
        key = 0.0 if tc.IsDefault() else tc.GetValue()
        angles[key] = {n: yxz_angles(quat_to_mat(q.GetReal(), *q.GetImaginary())) for n, q in zip(ajoints, rots)}
        targets[key] = np.array(target_attr.Get(tc))
    return rest, angles, targets


# ---- mesh volume and blend shapes ----

def mesh_topology(mesh):
    """(triangles, boundary loops) of a UsdGeom.Mesh (polygons fanned); each loop follows its boundary
    edges' triangles, so a fan (v_{i+1}, v_i, centre) caps it with the surface's orientation."""
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    idx = list(mesh.GetFaceVertexIndicesAttr().Get())
    tri, k = [], 0
    for c in counts:
        for i in range(1, c - 1):
            tri.append((idx[k], idx[k + i], idx[k + i + 1]))
        k += c
    if mesh.GetOrientationAttr().Get() == "leftHanded":
        tri = [(a, c, b) for a, b, c in tri]
    tri = np.array(tri, dtype=np.int64)
    if UsdGeom.PrimvarsAPI(mesh.GetPrim()).HasPrimvar("st"):  # split at UV seams: weld by position
        tri = weld(np.array(mesh.GetPointsAttr().Get(), dtype=float), tri)
    loops, _ = boundary_loops(tri)
    return tri, loops


class Shapes:
    """The blend shapes bound to one skinned mesh (none when it has no skel:blendShapes)."""

    def __init__(self, skin):
        self.skin = skin
        self.order = [str(t) for t in skin.GetBlendShapeOrder()] if skin.HasBlendShapes() else []
        self.query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(skin.GetPrim())) if self.order else None
        if self.query:
            self.point_indices = self.query.ComputeBlendShapePointIndices()
            self.offsets = self.query.ComputeSubShapePointOffsets()

    def weights(self, aq, tc):
        """The animation's weights at tc in the mesh's blend-shape order (UsdSkel's mapping)."""
        w = aq.ComputeBlendShapeWeights(tc)
        return self.skin.GetBlendShapeMapper().Remap(w) if w is not None else None

    def deform(self, points, weights):
        """Applies the blend shapes at `weights` (mesh order) to the bind-space `points` in place."""
        sub, shape_idx, sub_idx = self.query.ComputeSubShapeWeights(weights)
        return self.query.ComputeDeformedPoints(sub, shape_idx, sub_idx, self.point_indices, self.offsets, points)


# ---- spinerig's own stages ----

def check_spinerig(path):
    tag = path
    stage = Usd.Stage.Open(path)
    if not check(stage is not None, f"{tag}: opens"):
        return
    check(stage.GetDefaultPrim().IsValid(), f"{tag}: defaultPrim set", str(stage.GetDefaultPrim().GetPath()))
    check(UsdGeom.GetStageUpAxis(stage) == "Y", f"{tag}: upAxis = Y", UsdGeom.GetStageUpAxis(stage))
    check(UsdGeom.GetStageMetersPerUnit(stage) == 1.0, f"{tag}: metersPerUnit = 1")
    bad, warn = validate(stage)
    check(not bad, f"{tag}: UsdValidation reports no error ({len(warn)} warnings)",
          "; ".join(f"{e.GetName()}: {e.GetMessage()}" for e in bad[:5]))
    bindings, cache = skel_binding(stage)
    if not check(len(bindings) == 1, f"{tag}: UsdSkel.Cache finds one skeleton binding", f"{len(bindings)} found"):
        return
    b = bindings[0]
    skel = b.GetSkeleton()
    q = cache.GetSkelQuery(skel)
    aq = q.GetAnimQuery()
    if not check(bool(aq) and aq.GetPrim().IsA(UsdSkel.Animation), f"{tag}: the bound SkelAnimation is found",
                 str(aq.GetPrim().GetPath()) if aq else "no skel:animationSource"):
        return
    targets = [t for t in b.GetSkinningTargets() if t.GetPrim().IsA(UsdGeom.Mesh)]
    check(len(targets) == 1 and targets[0].HasJointInfluences(), f"{tag}: one skinned mesh",
          ", ".join(str(t.GetPrim().GetPath()) for t in targets))
    joints = [str(j) for j in skel.GetJointsAttr().Get()]
    vert = [j for j in joints if is_joint(j)]
    chain_ok = len(vert) >= 2 and joints[0] == "sacrum" and joints[1:1 + len(vert)] == vert and all(
        joints[i].rsplit("/", 1)[0] == joints[i - 1] for i in range(1, 1 + len(vert)))
    check(chain_ok, f"{tag}: joints form the chain sacrum/<bottom joint>/... ({len(vert)} vertebral joints)", ", ".join(joints[:3]) + ", ...")
    others = joints[1 + len(vert):]
    if others:  # the figure's neck, skull and limb bones: after the chain, each under a joint listed before it
        ok = all(not is_joint(o) and o.rsplit("/", 1)[0] in joints[:1 + len(vert) + k] for k, o in enumerate(others))
        check(ok, f"{tag}: {len(others)} further bones hang from joints listed before them (neck, skull, limbs)",
              ", ".join(o.split("/")[-1] for o in others[:6]) + ", ...")
    check(len(skel.GetRestTransformsAttr().Get() or []) == len(joints) == len(skel.GetBindTransformsAttr().Get() or []),
          f"{tag}: restTransforms and bindTransforms cover all {len(joints)} joints")
    bind_ok = all(Gf.IsClose(a, b, 1e-6) for a, b in zip(
        skel.GetBindTransformsAttr().Get(), q.ComputeJointSkelTransforms(Usd.TimeCode.Default(), True)))
    check(bind_ok, f"{tag}: bindTransforms = restTransforms composed down the chain (world rest)")
    bound = aq.GetPrim().GetPath()
    anims = [p for p in Usd.PrimRange(skel.GetPrim()) if p.IsA(UsdSkel.Animation)]
    check(bool(anims) and anims[0].GetPath() == bound, f"{tag}: {len(anims)} SkelAnimation(s) under the Skeleton, the first bound",
          ", ".join(p.GetName() for p in anims))
    for prim in anims:
        if prim.GetPath() == bound:
            check_animation(tag, stage, skel, q, targets, prim)
            continue
        # Switch the binding the way the README says (a stronger opinion on skel:animationSource),
        # here in the session layer, and check the clip through a fresh UsdSkel.Cache.
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().SetTargets([prim.GetPath()])
        bs, c2 = skel_binding(stage)
        q2 = c2.GetSkelQuery(skel)
        ok = bool(q2.GetAnimQuery()) and q2.GetAnimQuery().GetPrim().GetPath() == prim.GetPath()
        if check(ok, f"{tag}: rebinding skel:animationSource to {prim.GetName()} takes effect"):
            check_animation(tag, stage, skel, q2, [t for t in bs[0].GetSkinningTargets() if t.GetPrim().IsA(UsdGeom.Mesh)], prim)
        stage.GetSessionLayer().Clear()


def check_animation(tag, stage, skel, q, targets, prim):
    """Checks one SkelAnimation bound to `skel` (q its SkeletonQuery): arrays, targets, sums, skinning."""
    anim = UsdSkel.Animation(prim)
    tag = f"{tag} [{prim.GetName()}]"
    sampled = check_animation_arrays(tag, skel, anim)
    if sampled is None:
        return
    target_attr, rot_attr, static, tcs = sampled
    ajoints = [str(j) for j in anim.GetJointsAttr().Get()]
    check_animation_sums(tag, q, ajoints, target_attr, rot_attr, tcs)
    if targets:
        check_animation_skinning(tag, skel, q, anim, targets[0], tcs, rot_attr, ajoints, static)


def check_animation_arrays(tag, skel, anim):
    """Arrays authored for every joint, `spinerig:target` sampled with the rotations, a static pose's
    defaults equal to its one sample; returns (target attribute, rotations attribute, static, time codes)
    or None when there is no target to check against."""
    n = len(skel.GetJointsAttr().Get())
    sizes = {
        "translations": len(anim.GetTranslationsAttr().Get(Usd.TimeCode.EarliestTime()) or []),
        "rotations": len(anim.GetRotationsAttr().Get(Usd.TimeCode.EarliestTime()) or []),
        "scales": len(anim.GetScalesAttr().Get(Usd.TimeCode.EarliestTime()) or []),
    }
    check(all(v == n for v in sizes.values()), f"{tag}: translations, rotations, scales authored for all {n} joints",
          ", ".join(f"{k} {v}" for k, v in sizes.items()))
    target_attr = anim.GetPrim().GetAttribute("spinerig:target")
    if not check(target_attr.IsValid() and target_attr.GetTypeName() == "double3", f"{tag}: double3 spinerig:target on the SkelAnimation"):
        return None
    rot_attr = anim.GetRotationsAttr()
    static = rot_attr.Get() is not None
    tcs = time_codes(rot_attr) + ([Usd.TimeCode.Default()] if static else [])
    check(rot_attr.GetNumTimeSamples() > 0 and list(target_attr.GetTimeSamples()) == list(rot_attr.GetTimeSamples()),
          f"{tag}: spinerig:target is sampled at the rotations' {rot_attr.GetNumTimeSamples()} time codes")
    if static:  # a static pose: defaults equal to the single sample
        same = rot_attr.GetNumTimeSamples() == 1 and list(rot_attr.Get()) == list(rot_attr.Get(rot_attr.GetTimeSamples()[0])) \
            and target_attr.Get() == target_attr.Get(target_attr.GetTimeSamples()[0])
        check(same, f"{tag}: static pose: default rotations and target equal their single time sample")
    return target_attr, rot_attr, static, tcs


def check_animation_sums(tag, q, ajoints, target_attr, rot_attr, tcs):
    """The raw rotations and ComputeJointLocalTransforms sum to `spinerig:target` at every time code."""
    rig_idx = [i for i, j in enumerate(ajoints) if is_joint(j)]
    order = [str(j) for j in q.GetJointOrder()]
    worst_raw, worst_q, at_raw, at_q = 0.0, 0.0, None, None
    for tc in tcs:
        target = np.array(target_attr.Get(tc))
        rots = rot_attr.Get(tc)
        raw = sum(yxz_angles(quat_to_mat(rots[i].GetReal(), *rots[i].GetImaginary())) for i in rig_idx)
        err = float(np.max(np.abs(raw - target)))
        if err >= worst_raw:
            worst_raw, at_raw = err, tc
        locs = q.ComputeJointLocalTransforms(tc)
        via_q = sum(yxz_angles(gf_rot(locs[order.index(ajoints[i])])) for i in rig_idx)
        err = float(np.max(np.abs(via_q - target)))
        if err >= worst_q:
            worst_q, at_q = err, tc
    check(worst_raw <= TOL_SUM, f"{tag}: raw rotations sum to spinerig:target at all {len(tcs)} time codes (≤ {TOL_SUM}°)",
          f"worst {worst_raw:.2e}° at {at_raw}")
    check(worst_q <= TOL_SUM, f"{tag}: ComputeJointLocalTransforms sums to spinerig:target at all {len(tcs)} time codes (≤ {TOL_SUM}°)",
          f"worst {worst_q:.2e}° at {at_q}")


def check_animation_skinning(tag, skel, q, anim, skin, tcs, rot_attr, ajoints, static):
    """Blend shapes, the skinned volume at every time code, and that skinning moves (or, at rest, keeps) the mesh."""
    mesh = UsdGeom.Mesh(skin.GetPrim())
    rest = Vt.Vec3fArray(mesh.GetPointsAttr().Get())
    shapes = Shapes(skin)
    if shapes.order or anim.GetBlendShapesAttr().HasAuthoredValue():
        check_blendshapes(tag, anim, q, shapes, tcs, rot_attr, ajoints)
    use_shapes = bool(shapes.order)

    def skinned(tc, with_shapes=True):
        pts = Vt.Vec3fArray(rest)
        ok = True
        if with_shapes and use_shapes:
            w = shapes.weights(q.GetAnimQuery(), tc)
            ok = w is not None and shapes.deform(pts, w)
        ok = skin.ComputeSkinnedPoints(q.ComputeSkinningTransforms(tc), pts, tc) and ok
        return ok, np.array(pts, dtype=float)

    topo = mesh_topology(mesh)
    v0 = volume(np.array(rest, dtype=float), *topo)
    worst, worst_plain, at, all_ok = 0.0, 0.0, None, True
    for tc in tcs:
        ok, p = skinned(tc)
        all_ok = all_ok and ok
        e = volume(p, *topo) / v0 - 1.0
        if abs(e) >= abs(worst):
            worst, at = e, tc
        if use_shapes:
            e = volume(skinned(tc, False)[1], *topo) / v0 - 1.0
            worst_plain = e if abs(e) > abs(worst_plain) else worst_plain
    what = "blend shapes, then ComputeSkinnedPoints" if use_shapes else "ComputeSkinnedPoints, no blend shapes"
    plain = f"; without blend shapes {worst_plain * 100:+.2f} %" if use_shapes else ""
    check(all_ok and v0 > 1e-6 and abs(worst) <= TOL_VOLUME,
          f"{tag}: volume ({what}) within ±{TOL_VOLUME * 100:.0f} % of the bind mesh at all {len(tcs)} time codes",
          f"bind {v0 * 1000:.2f} L, {len(topo[1])} open loops capped, worst {worst * 100:+.2f} % at {at}{plain}")

    if not static:
        mid = tcs[len(tcs) // 2]
        ok0, p0 = skinned(tcs[0])
        ok1, p1 = skinned(mid)
        d = float(np.max(np.linalg.norm(p1 - p0, axis=1)))
        check(ok0 and ok1 and d > 1e-3, f"{tag}: ComputeSkinnedPoints deforms the mesh between time codes {tcs[0].GetValue():g} and {mid.GetValue():g}",
              f"max displacement {d * 1000:.1f} mm")
        return
    ok, p = skinned(tcs[0])
    d = float(np.max(np.linalg.norm(p - np.array(rest), axis=1)))
    posed = any(not Gf.IsClose(a, b, 1e-6) for a, b in zip(skel.GetRestTransformsAttr().Get(), q.ComputeJointLocalTransforms(tcs[0])))
    if posed:
        check(ok and d > 1e-3, f"{tag}: ComputeSkinnedPoints poses the mesh away from its bind pose", f"max displacement {d * 1000:.1f} mm")
    else:
        check(ok and d < 1e-5, f"{tag}: the pose is the rest pose and ComputeSkinnedPoints leaves the mesh in its bind pose",
              f"max displacement {d * 1000:.4f} mm")


def check_blendshapes(tag, anim, q, shapes, tcs, rot_attr, ajoints):
    """The blend-shape half of a spinerig SkelAnimation (see the module doc)."""
    names = [str(t) for t in (anim.GetBlendShapesAttr().Get() or [])]
    check(bool(names) and names == shapes.order,
          f"{tag}: blendShapes lists the mesh's {len(shapes.order)} skel:blendShapes in the same order",
          f"animation {names[:4]}..., mesh {shapes.order[:4]}..." if names != shapes.order else "")
    bq = shapes.query
    if bq is None:
        check(False, f"{tag}: the mesh has the blend shapes its animation names")
        return
    n_mesh = len(UsdGeom.Mesh(shapes.skin.GetPrim()).GetPointsAttr().Get())
    bad = []
    for i in range(bq.GetNumBlendShapes()):
        bs = bq.GetBlendShape(i)
        idx = list(bs.GetPointIndicesAttr().Get() or [])
        off = bs.GetOffsetsAttr().Get() or []
        # A shape that swells nowhere (fitted to a character whose skin at that joint follows other
        # bones) keeps its place in the two-per-joint layout as one zero offset; any other needs one.
        placeholder = len(idx) == 1 and len(off) == 1 and off[0].GetLength() == 0
        if not idx or len(idx) != len(off) or max(idx) >= n_mesh or min(idx) < 0 or not (placeholder or any(o.GetLength() > 0 for o in off)):
            bad.append(str(bs.GetPrim().GetName()))
    check(bq.GetNumBlendShapes() == len(shapes.order) and not bad,
          f"{tag}: {bq.GetNumBlendShapes()} BlendShapes, each with one offset per point index on the {n_mesh}-point mesh, nonzero (sparse) or a single zero placeholder",
          f"bad: {bad[:4]}" if bad else "")
    w_attr = anim.GetBlendShapeWeightsAttr()
    static = w_attr.Get() is not None and rot_attr.Get() is not None
    check(list(w_attr.GetTimeSamples()) == list(rot_attr.GetTimeSamples()),
          f"{tag}: blendShapeWeights is sampled at the rotations' {rot_attr.GetNumTimeSamples()} time codes",
          f"{w_attr.GetNumTimeSamples()} samples")
    if static:
        check(list(w_attr.Get()) == list(w_attr.Get(w_attr.GetTimeSamples()[0])),
              f"{tag}: static pose: default blendShapeWeights equal the single time sample")
    order = [str(j) for j in q.GetJointOrder()]
    rest_local = {j.split("/")[-1]: yxz_angles(gf_rot(m)) for j, m in zip(order, q.GetSkeleton().GetRestTransformsAttr().Get())}
    leaf = [j.split("/")[-1] for j in ajoints]
    aq = q.GetAnimQuery()
    mismatch, outside, wrong_side = 0.0, [], []
    samples = {}  # shape -> [(beyond rest, weight)]
    relax = [(k, n, relax_example(n)) for k, n in enumerate(names) if relax_example(n) is not None]
    chain = [j for j in leaf if f"flex_{j}" in names]
    rest_sums = np.sum([rest_local[j] for j in chain], axis=0) if chain else np.zeros(3)
    relax_worst, relax_where = 0.0, ""
    for tc in tcs:
        raw = list(w_attr.Get(tc))
        got = list(shapes.weights(aq, tc))
        mismatch = max(mismatch, max((abs(a - b) for a, b in zip(raw, got)), default=1.0), 0.0 if len(raw) == len(got) == len(names) else 1.0)
        rots = rot_attr.Get(tc)
        angles = {leaf[i]: yxz_angles(quat_to_mat(r.GetReal(), *r.GetImaginary())) for i, r in enumerate(rots)}
        flex = {j: a[0] for j, a in angles.items()}
        if relax:
            want = relax_weights(rest_sums, np.sum([angles[j] for j in chain], axis=0), [e for _, _, e in relax])
            for (k, n, _), wv in zip(relax, want):
                if abs(raw[k] - wv) > relax_worst:
                    relax_worst, relax_where = abs(raw[k] - wv), f"{n}: {raw[k]:.6f}, want {wv:.6f} at {tc}"
        for name, w in zip(names, raw):
            if not 0.0 <= w <= 1.0:
                outside.append(f"{name}={w} at {tc}")
            if name == "breath" or relax_example(name) is not None:  # from the clip's keys / the pose's sums
                continue
            side, _, joint = name.partition("_")
            if side not in ("flex", "ext") or joint not in flex:
                wrong_side.append(f"{name}: not flex_/ext_ of a joint")
                continue
            beyond = (flex[joint] - rest_local[joint][0]) * (1.0 if side == "flex" else -1.0)
            if (w > TOL_WEIGHT and beyond < -1e-3) or (w < TOL_WEIGHT and beyond > 1e-2):
                wrong_side.append(f"{name}={w:.4f} with {beyond:+.4f}° beyond rest at {tc}")
            samples.setdefault(name, []).append((beyond, w))
    check(mismatch == 0.0, f"{tag}: the weights UsdSkel resolves for the mesh are the written ones at all {len(tcs)} time codes",
          f"worst difference {mismatch:.2e}")
    check(not outside, f"{tag}: every weight lies in [0, 1]", "; ".join(outside[:3]))
    if relax:
        check(relax_worst <= 1e-3, f"{tag}: the {len(relax)} relax shapes weigh what radial-basis interpolation over the rotations' sums gives (≤ 1e-3)",
              f"worst {relax_worst:.1e}" + (f" ({relax_where})" if relax_where else ""))
    check(not wrong_side, f"{tag}: flex_J is nonzero only with J flexed past rest, ext_J only extended past rest",
          "; ".join(wrong_side[:3]))
    worst, where = 0.0, ""
    for name, pairs in samples.items():
        lin = [(b, w) for b, w in pairs if 0.02 < w < 0.999]
        if not lin:
            continue
        k = max(lin, key=lambda bw: bw[1])  # the slope from the largest unsaturated weight
        slope = k[1] / k[0]
        for b, w in pairs:
            want = min(1.0, max(0.0, slope * b))
            e = abs(w - want)
            if e > worst:
                worst, where = e, f"{name}: {w:.6f} for {b:.4f}° beyond rest, linear {want:.6f}"
    check(worst <= 1e-3, f"{tag}: weights are (angle beyond rest) / range, one range per shape, saturating at 1",
          f"worst deviation {worst:.2e}" + (f" ({where})" if where else ""))


# ---- Blender's stages (round trip) ----

def check_pair(blender_path, spinerig_path):
    tag = f"{blender_path} (vs {spinerig_path})"
    stage = Usd.Stage.Open(blender_path)
    ref = Usd.Stage.Open(spinerig_path)
    if not check(stage is not None and ref is not None, f"{tag}: both stages open"):
        return
    up = UsdGeom.GetStageUpAxis(stage)
    c = rot("x", 90.0) if up == "Z" else np.eye(3)
    check(up in ("Y", "Z"), f"{tag}: upAxis {up}; axis conversion C = {'Rx(+90°)' if up == 'Z' else 'identity'}")
    rest_ref, angles_ref, targets_ref = spinerig_reference(ref)
    bindings, cache = skel_binding(stage)
    skels = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    if not check(len(skels) == 1, f"{tag}: one Skeleton", f"{len(skels)} found"):
        return
    skel = UsdSkel.Skeleton(skels[0])
    q = cache.GetSkelQuery(skel) if bindings else None
    if q is None or not q:
        cache = UsdSkel.Cache()
        roots = [UsdSkel.Root(p) for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
        for r in roots:
            cache.Populate(r, Usd.TraverseInstanceProxies())
        q = cache.GetSkelQuery(skel)
    aq = q.GetAnimQuery()
    if not check(bool(aq), f"{tag}: the skeleton has a bound SkelAnimation"):
        return
    check(any(t.HasJointInfluences() for b in bindings for t in b.GetSkinningTargets()), f"{tag}: a skinned mesh is bound to it")
    order = [str(j).split("/")[-1] for j in q.GetJointOrder()]
    missing = [n for n in rest_ref if n not in order]
    if not check(not missing, f"{tag}: Blender's skeleton has every joint of spinerig's ({len(rest_ref)})", f"missing {missing}"):
        return
    to_world = skel.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    world_rot = gf_rot(to_world)
    scale = float(np.cbrt(abs(np.linalg.det(np.array([[to_world[i][j] for j in range(3)] for i in range(3)])))))
    binds = {n: m * to_world for n, m in zip(order, skel.GetBindTransformsAttr().Get())}
    pos_err = max(float(np.linalg.norm(gf_pos(binds[n]) - c @ rest_ref[n][1])) for n in rest_ref)
    check(pos_err <= TOL_POS, f"{tag}: joint positions = C · spinerig's (≤ {TOL_POS * 1000} mm)", f"worst {pos_err * 1000:.4f} mm")
    stage_times = aq.GetJointTransformTimeSamples()
    tps_b = stage.GetTimeCodesPerSecond()
    tps_r = ref.GetTimeCodesPerSecond()
    # Blender writes frames; spinerig writes time codes at its fps: match by seconds.
    ref_times = sorted(angles_ref)
    check(len(stage_times) >= len(ref_times) or len(ref_times) == 1,
          f"{tag}: Blender's animation has {len(stage_times)} time samples for spinerig's {len(ref_times)}")
    start_b = stage.GetStartTimeCode()

    def tb_of(tr):
        """Blender's time code for spinerig's time code tr (matched in seconds from the start)."""
        if len(ref_times) > 1:
            return Usd.TimeCode(start_b + tr / tps_r * tps_b)
        return Usd.TimeCode(stage_times[0] if stage_times else start_b)

    worst_joint, worst_sum, where = pair_errors(q, order, rest_ref, angles_ref, targets_ref, ref_times, tb_of, (c, world_rot, binds))
    check(worst_joint <= TOL_ROUNDTRIP, f"{tag}: every joint angle at all {len(ref_times)} keys matches spinerig's (≤ {TOL_ROUNDTRIP}°)",
          f"worst {worst_joint:.2e}° ({where})" if where else "worst 0")
    check(worst_sum <= TOL_ROUNDTRIP, f"{tag}: the sums match spinerig:target at all keys (≤ {TOL_ROUNDTRIP}°)", f"worst {worst_sum:.2e}°")
    skins = [t for b in bindings for t in b.GetSkinningTargets() if t.HasJointInfluences() and t.GetPrim().IsA(UsdGeom.Mesh)]
    if skins:
        check_pair_blendshapes(tag, ref, q, skins[0], ref_times, tb_of)


def pair_errors(q, order, rest_ref, angles_ref, targets_ref, ref_times, tb_of, frames):
    """The worst joint-angle error (and where) and the worst sum error, degrees, of Blender's skeleton
    against spinerig's at every key; `frames` = (axis conversion C, the skeleton's world rotation, the
    joints' world bind transforms)."""
    c, world_rot, binds = frames
    worst_joint, worst_sum, where = 0.0, 0.0, ""
    parents = {}
    for full in q.GetJointOrder():
        parts = str(full).split("/")
        parents[parts[-1]] = parts[-2] if len(parts) > 1 else None
    for tr in ref_times:
        tb = tb_of(tr)
        skel_xf = q.ComputeJointSkelTransforms(tb)
        w = {}
        for n, m in zip(order, skel_xf):
            if n not in rest_ref:
                continue
            f_t = world_rot @ gf_rot(m)
            f_rest = gf_rot(binds[n])
            w[n] = c.T @ f_t @ f_rest.T @ c @ rest_ref[n][0]
        total = np.zeros(3)
        for n in rest_ref:
            if n == "sacrum":
                continue
            p = parents.get(n)
            local = w[p].T @ w[n]
            a = yxz_angles(local)
            if is_joint(n):
                total += a
            e = float(np.max(np.abs(a - angles_ref[tr][n])))
            if e > worst_joint:
                worst_joint, where = e, f"{n} at time code {tr}"
        e = float(np.max(np.abs(total - targets_ref[tr])))
        worst_sum = max(worst_sum, e)
    return worst_joint, worst_sum, where


def check_pair_blendshapes(tag, ref, q, skin, ref_times, tb_of):
    """Blend shapes and volume after the round trip. Blender's glTF importer turns the morph targets into
    shape keys and its USD exporter (export_shapekeys, on by default) writes them back as BlendShapes
    (dense or sparse, its own order on the SkelAnimation, so UsdSkel's blend-shape mapper is exercised)
    with the weights as blendShapeWeights. When spinerig's stage has blend shapes, Blender's must have
    the same names, and at every key the weights UsdSkel resolves for Blender's mesh must equal
    spinerig's by name (≤ 1e-4). For every pair: Blender's mesh, deformed the UsdSkel way (blend shapes,
    then ComputeSkinnedPoints), keeps its volume within ±5 % of its bind pose at every key."""
    ref_skel = next(UsdSkel.Skeleton(p) for p in ref.Traverse() if p.IsA(UsdSkel.Skeleton))
    ref_anim = UsdSkel.Animation(ref.GetPrimAtPath(UsdSkel.BindingAPI(ref_skel.GetPrim()).GetAnimationSourceRel().GetTargets()[0]))
    ref_names = [str(t) for t in (ref_anim.GetBlendShapesAttr().Get() or [])]
    shapes = Shapes(skin)
    aq = q.GetAnimQuery()
    if ref_names:
        if not check(sorted(shapes.order) == sorted(ref_names),
                     f"{tag}: Blender's mesh carries spinerig's {len(ref_names)} blend shapes (its shape keys), same names",
                     f"Blender has {len(shapes.order)}: {shapes.order[:3]}"):
            return
        worst, where = 0.0, ""
        for tr in ref_times:
            want = dict(zip(ref_names, ref_anim.GetBlendShapeWeightsAttr().Get(Usd.TimeCode(tr))))
            got = shapes.weights(aq, tb_of(tr))
            if got is None:
                worst, where = 1.0, f"no weights at {tr}"
                continue
            for n, w in zip(shapes.order, got):
                if abs(w - want[n]) > worst:
                    worst, where = abs(w - want[n]), f"{n} at time code {tr}: {w:.6f} vs {want[n]:.6f}"
        check(worst <= TOL_WEIGHT, f"{tag}: Blender's blendShapeWeights equal spinerig's by name at all {len(ref_times)} keys (≤ {TOL_WEIGHT})",
              f"worst {worst:.1e}" + (f" ({where})" if where else ""))
    mesh = UsdGeom.Mesh(skin.GetPrim())
    rest = Vt.Vec3fArray(mesh.GetPointsAttr().Get())
    topo = mesh_topology(mesh)
    n_joints = len(q.GetJointOrder())
    bind = Vt.Vec3fArray(rest)
    skin.ComputeSkinnedPoints(Vt.Matrix4dArray([Gf.Matrix4d(1.0)] * n_joints), bind, Usd.TimeCode.Default())
    v0 = volume(np.array(bind, dtype=float), *topo)
    worst, at = 0.0, None
    for tr in ref_times:
        tb = tb_of(tr)
        pts = Vt.Vec3fArray(rest)
        if shapes.order:
            shapes.deform(pts, shapes.weights(aq, tb))
        skin.ComputeSkinnedPoints(q.ComputeSkinningTransforms(tb), pts, tb)
        e = volume(np.array(pts, dtype=float), *topo) / v0 - 1.0
        if abs(e) >= abs(worst):
            worst, at = e, tr
    what = "blend shapes, then ComputeSkinnedPoints" if shapes.order else "ComputeSkinnedPoints, no blend shapes"
    check(v0 > 1e-6 and abs(worst) <= TOL_VOLUME, f"{tag}: Blender's mesh ({what}) keeps its volume within ±{TOL_VOLUME * 100:.0f} % at all {len(ref_times)} keys",
          f"bind {v0 * 1000:.2f} L, worst {worst * 100:+.2f} % at time code {at}")


def main(argv):
    ap = argparse.ArgumentParser(description="Check spinerig's .usda stages and Blender's USD round trips with usd-core (see the module doc).")
    ap.add_argument("files", nargs="*", metavar="FILE.usda", help="spinerig stages")
    ap.add_argument("--pair", nargs=2, action="append", default=[], metavar=("BLENDER.usd", "SPINERIG.usda"),
                    help="compare Blender's USD export with spinerig's stage (repeatable)")
    args = ap.parse_args(argv)
    if not args.files and not args.pair:
        ap.error("give at least one FILE.usda or --pair")
    check(self_test(), "YXZ split inverts q = qy·qx·qz")
    files, pairs = args.files, args.pair
    for f in files:
        try:
            check_spinerig(f)
        except Exception as e:  # a crash is a failed check, with its reason
            check(False, f"{f}: checked without error", f"{type(e).__name__}: {e}")
    for b, s in pairs:
        try:
            check_pair(b, s)
        except Exception as e:
            check(False, f"{b}: round trip checked without error", f"{type(e).__name__}: {e}")
    finish()


if __name__ == "__main__":
    main(sys.argv[1:])
