"""The .usda a user gets: the README's rebinding layer parses and switches the clip (usd-core), and the
Skeleton carries the joint limits and rests it documents (absolute and relative to rest)."""

import pathlib
import re
import textwrap

from pxr import Sdf, Usd, UsdSkel

import spinerig

ROOT = pathlib.Path(__file__).resolve().parents[2]


def readme_layer():
    """The usda block under the README's rebinding paragraph (between its ```usda fences)."""
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- rebind -->\s*```usda\n(.*?)```", text, re.S)
    assert m, "README has a usda rebinding example after <!-- rebind -->"
    return textwrap.dedent(m.group(1))


def test_readme_rebinding_layer_parses_and_binds_another_clip(tmp_path):
    spinerig.bake(["breathing", "roll", "circle"], tmp_path / "clips.usda")
    layer = tmp_path / "play_roll.usda"
    layer.write_text(readme_layer())
    assert Sdf.Layer.FindOrOpen(str(layer)) is not None  # parses
    stage = Usd.Stage.Open(str(layer))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/spinerig/skeleton"))
    targets = UsdSkel.BindingAPI(skel).GetAnimationSourceRel().GetTargets()
    assert [str(t) for t in targets] == ["/spinerig/skeleton/roll"]
    query = UsdSkel.Cache().GetSkelQuery(skel)
    assert query.GetAnimQuery().GetPrim().GetName() == "roll"
    # The file alone still binds its first clip.
    first = Usd.Stage.Open(str(tmp_path / "clips.usda"))
    rel = UsdSkel.BindingAPI(UsdSkel.Skeleton(first.GetPrimAtPath("/spinerig/skeleton"))).GetAnimationSourceRel()
    assert [str(t) for t in rel.GetTargets()] == ["/spinerig/skeleton/breathing"]


def test_skeleton_carries_limits_and_rests(tmp_path):
    for rig_name in ("male-95", str(ROOT / "rigs" / "cervical-25.json")):
        path = tmp_path / f"pose_{pathlib.Path(rig_name).stem}.usda"
        spinerig.pose(path, rig=rig_name)
        stage = Usd.Stage.Open(str(path))
        assert stage.GetTimeCodesPerSecond() == stage.GetPrimAtPath("/spinerig").GetAttribute("spinerig:fps").Get()
        prim = stage.GetPrimAtPath("/spinerig/skeleton")
        joints = [str(j).split("/")[-1] for j in UsdSkel.Skeleton(prim).GetJointsAttr().Get()]
        get = lambda name: [tuple(v) for v in prim.GetAttribute(name).Get()]
        rest, lo, hi = get("spinerig:rest"), get("spinerig:limits:min"), get("spinerig:limits:max")
        rlo, rhi = get("spinerig:limitsFromRest:min"), get("spinerig:limitsFromRest:max")
        assert prim.GetAttribute("spinerig:limits:min").GetVariability() == Sdf.VariabilityUniform
        assert len(rest) == len(lo) == len(hi) == len(rlo) == len(rhi) == len(joints)
        assert joints[0] == "sacrum" and rest[0] == lo[0] == hi[0] == (0, 0, 0)
        rig = {j["name"]: j for j in spinerig.rig(rig_name)["joints"]}
        n = len(rig)
        assert set(joints[1:1 + n]) == set(rig)
        # The figure's further bones (neck, skull, limbs) follow the chain and carry zeros, as `sacrum`.
        assert not set(joints[1 + n:]) & set(rig) and all(rest[k] == lo[k] == hi[k] == (0, 0, 0) for k in range(1 + n, len(joints)))
        dofs = ("flexion", "axial", "lateral")
        for k, name in enumerate(joints[1:1 + n], start=1):
            j = rig[name]
            for d, dof in enumerate(dofs):
                assert abs(rest[k][d] - j["rest"][dof]) < 1e-6
                assert abs(lo[k][d] - j["limits"][dof][0]) < 1e-6 and abs(hi[k][d] - j["limits"][dof][1]) < 1e-6
                assert abs(rlo[k][d] - (j["limits"][dof][0] - j["rest"][dof])) < 1e-6
                assert abs(rhi[k][d] - (j["limits"][dof][1] - j["rest"][dof])) < 1e-6
                assert rlo[k][d] <= 0 <= rhi[k][d]


def test_gltf_joint_extras_give_limits_both_ways(tmp_path):
    import json
    import struct
    path = tmp_path / "rest.glb"
    spinerig.pose(path, rig="female-5")
    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n])
    rig = {j["name"]: j for j in spinerig.rig("female-5")["joints"]}
    seen = 0
    for node in doc["nodes"]:
        j = rig.get(node.get("name"))
        if j is None:
            continue
        ex = node["extras"]
        assert ex["limits"] == j["limits"] and ex["rest"] == j["rest"]
        for dof in ("flexion", "axial", "lateral"):
            assert ex["limits_from_rest"][dof] == [j["limits"][dof][0] - j["rest"][dof], j["limits"][dof][1] - j["rest"][dof]]
        seen += 1
    assert seen == len(rig)
