"""Tests of the spinerig Python module against the spinerig command line (the same crate).

The CLI binary is $SPINERIG_BIN (default target/release/spinerig); scripts/test.sh builds both.
"""

import json
import re
import os
import pathlib
import subprocess

import pytest
from hypothesis import given, settings, strategies as st

import spinerig

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("SPINERIG_BIN", str(ROOT / "target" / "release" / "spinerig"))


def cli(*args, check=True):
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"spinerig {args} failed: {r.stderr}")
    return r


def sentences(message):
    """The problem sentences of an error message, without its location (`spinerig:`, `command line:`)
    and without the name of the argument each one is about (`from_` here, `--from` on the CLI)."""
    line = message.strip().splitlines()[-1]
    body = line.removeprefix("error: ").split(": ", 1)[1]
    body = re.sub(r"^\d+ problems: ", "", body)
    return [re.sub(r"^`[^`]*` ", "", p) for p in re.split(r"; (?=`)", body)]


def cli_json(*args):
    return json.loads(cli(*args).stdout)


def test_figure1_equals_cli_json():
    got = spinerig.bend((-52, 58, -7), "male-95")
    assert got == cli_json("bend", "--target", "-52,58,-7", "--rig", "male-95", "--json")
    assert set(got) == {"target", "sum", "reached", "joints"}
    assert got["reached"] == {"flexion": True, "axial": True, "lateral": True}
    assert abs(sum(j["axial"] for j in got["joints"]) - 58) < 1e-6


RIG = spinerig.rig("adult-average")
NAMES = [j["name"] for j in RIG["joints"]]
joint = st.one_of(st.none(), st.sampled_from(NAMES), st.integers(0, len(NAMES) - 1))
angle = st.floats(-150, 150, allow_nan=False).map(lambda x: round(x, 3))


@settings(max_examples=60, deadline=None)
@given(
    target=st.tuples(angle, angle, angle),
    rig=st.sampled_from(spinerig.BUILTIN_RIGS),
    frm=joint,
    to=joint,
    initiator=joint,
    resistor=joint,
    resistance=st.one_of(st.none(), st.floats(0, 1).map(lambda x: round(x, 3))),
    zero_interp=st.booleans(),
)
def test_bend_matches_cli_on_random_input(target, rig, frm, to, initiator, resistor, resistance, zero_interp):
    """Same floats as `bend --json` for any option mix, or the same error sentence."""
    args = ["bend", "--target", ",".join(map(str, target)), "--rig", rig, "--json",
            "--zero-interp", "yes" if zero_interp else "no"]
    for flag, v in (("--from", frm), ("--to", to), ("--initiator", initiator), ("--resistor", resistor), ("--resistance", resistance)):
        if v is not None:
            args += [flag, str(v)]
    r = cli(*args, check=False)
    kw = dict(from_=frm, to=to, initiator=initiator, resistor=resistor, resistance=resistance, zero_interp=zero_interp)
    if r.returncode != 0:
        with pytest.raises(spinerig.Error) as e:
            spinerig.bend(target, rig, **kw)
        # The sentences are the CLI's (the location and the argument names are the module's own).
        assert sentences(str(e.value)) == sentences(r.stderr), (str(e.value), r.stderr)
        return
    got = spinerig.bend(target, rig, **kw)
    assert got == json.loads(r.stdout)


@settings(max_examples=25, deadline=None)
@given(first=st.tuples(angle, angle, angle), second=st.tuples(angle, angle, angle))
def test_chained_bends_match_cli_current(tmp_path_factory, first, second):
    """`current=` takes the mapping bend() returns, as `--current` takes the JSON file."""
    a = spinerig.bend(first)
    p = tmp_path_factory.mktemp("pose") / "a.json"
    p.write_text(json.dumps(a))
    b = spinerig.bend(second, current=a)
    assert b == cli_json("bend", "--target", ",".join(map(str, second)), "--current", p, "--json")
    assert spinerig.bend(second, current=str(p)) == b


def test_target_as_mapping_and_joint_indices():
    a = spinerig.bend({"flexion": 20, "axial": 0, "lateral": 0}, from_="T12_L1", to="L5_S1", initiator="L4_L5")
    b = spinerig.bend((20, 0, 0), from_=12, to=17, initiator=16)
    assert a == b
    frozen = {j["name"]: j for j in spinerig.rig()["joints"][:12]}
    for j in a["joints"][:12]:
        assert j["flexion"] == frozen[j["name"]]["rest"]["flexion"]


def test_rig_equals_rig_show_json():
    for name in spinerig.BUILTIN_RIGS:
        assert spinerig.rig(name) == cli_json("rig", "show", "--rig", name, "--json")
    path = ROOT / "rigs" / "cervical-25.json"
    r = spinerig.rig(str(path))
    assert len(r["joints"]) == 25
    assert spinerig.rig(path) == r  # a PathLike works too
    # A rig mapping is accepted wherever a rig is.
    assert spinerig.bend((10, 5, 5), r) == spinerig.bend((10, 5, 5), str(path))


def test_errors_are_value_errors_with_the_cli_sentence():
    assert issubclass(spinerig.Error, ValueError)
    with pytest.raises(spinerig.Error) as e:
        spinerig.rig("nope")
    assert sentences(str(e.value)) == sentences(cli("rig", "show", "--rig", "nope", check=False).stderr)
    with pytest.raises(spinerig.Error, match="no joint `T99` in rig `adult-average`"):
        spinerig.bend((0, 0, 0), initiator="T99")
    stderr = cli("bend", "--target", "0,0,0", "--initiator", "T99", check=False).stderr
    assert "no joint `T99` in rig `adult-average`" in stderr
    with pytest.raises(spinerig.Error, match="resistance"):
        spinerig.bend((0, 0, 0), resistance=2)
    with pytest.raises(spinerig.Error, match="three degrees"):
        spinerig.bend((1, 2))
    with pytest.raises(spinerig.Error, match="finite"):
        spinerig.bend((1, float("nan"), 2))
    with pytest.raises(spinerig.Error, match="joint name"):
        spinerig.bend((1, 2, 3), from_=1.5)
    with pytest.raises(spinerig.Error, match="lacks joint"):
        spinerig.bend((1, 2, 3), current={"joints": []})
    with pytest.raises(spinerig.Error, match="extension"):
        spinerig.bake("roll", "out.fbx")
    with pytest.raises(spinerig.Error, match="not a built-in clip|neither a built-in clip"):
        spinerig.bake("nope", "out.glb")


def test_bake_and_pose_write_the_cli_bytes(tmp_path):
    for ext in ("glb", "usda"):
        mine = tmp_path / f"py.{ext}"
        theirs = tmp_path / f"cli.{ext}"
        assert spinerig.bake(["breathing", "roll"], mine, rig="female-5", fps=24) == [str(mine)]
        cli("bake", "breathing", "roll", "--rig", "female-5", "--fps", "24", "--quiet", "-o", theirs)
        assert mine.read_bytes() == theirs.read_bytes()
        mine = tmp_path / f"pose_py.{ext}"
        theirs = tmp_path / f"pose_cli.{ext}"
        spinerig.pose(mine, (-52, 58, -7), "male-95", skin="slices", resistor="T6_T7", resistance=0.5)
        cli("pose", "--target", "-52,58,-7", "--rig", "male-95", "--skin", "slices", "--resistor", "T6_T7",
            "--resistance", "0.5", "-o", theirs)
        assert mine.read_bytes() == theirs.read_bytes()
    # Coupling and a re-sized body reach the asset as they do from the command line.
    mine, theirs = tmp_path / "coupled_py.glb", tmp_path / "coupled_cli.glb"
    spinerig.pose(mine, (20, 0, 25), "female-5", coupling=True, coupled_limits=True, stature=1.62, weight=70)
    cli("pose", "--target", "20,0,25", "--rig", "female-5", "--coupling", "on", "--coupled-limits", "on",
        "--stature", "1.62", "--weight", "70", "-o", theirs)
    assert mine.read_bytes() == theirs.read_bytes()
    plain = tmp_path / "plain.glb"
    spinerig.pose(plain, (20, 0, 25), "female-5")
    assert plain.read_bytes() != mine.read_bytes()
    spinerig.bake("breathing", mine, rig="male-95", stature=1.80, fps=10)
    cli("bake", "breathing", "--rig", "male-95", "--stature", "1.80", "--fps", "10", "--quiet", "-o", theirs)
    assert mine.read_bytes() == theirs.read_bytes()
    assert spinerig.rig("male-95", stature=1.8) == cli_json("rig", "show", "--rig", "male-95", "--stature", "1.8", "--json")
    with pytest.raises(spinerig.Error, match="stature"):
        spinerig.pose(tmp_path / "tall.glb", stature=7.0)
    out = spinerig.pose(tmp_path / "rest.gltf")
    assert out == [str(tmp_path / "rest.gltf"), str(tmp_path / "rest.bin")]
    with pytest.raises(spinerig.Error, match="duration"):
        spinerig.bake("roll", tmp_path / "x.glb", cycles=2, duration=3)


def test_play_frames_sum_to_their_targets():
    p = spinerig.play("roll", "male-95", fps=10)
    assert p["name"] == "roll" and p["fps"] == 10 and p["duration"] == 10
    assert len(p["frames"]) == 101 and len(p["targets"]) == 101
    assert p["joints"] == [j["name"] for j in spinerig.rig("male-95")["joints"]]
    for frame, target in zip(p["frames"], p["targets"]):
        for d in range(3):
            assert abs(sum(j[d] for j in frame) - target[d]) < 1e-6
    # The frames are the poses the solver gives: the roll moves a long way and ends at rest.
    assert max(abs(t[0] - p["targets"][0][0]) for t in p["targets"]) > 80
    rest = spinerig.rig("male-95")["joints"]
    for j, r in zip(p["frames"][-1], rest):
        assert abs(j[0] - r["rest"]["flexion"]) < 1e-6
    assert len(spinerig.play("breathing", duration=12)["frames"]) == 12 * 30 + 1


def test_corrective_weights_follow_flexion_beyond_rest():
    rig = spinerig.rig()
    rest = spinerig.corrective_weights(spinerig.pose_mapping([[j["rest"][d] for d in ("flexion", "axial", "lateral")] for j in rig["joints"]]))
    assert len(rest) == 2 * len(rig["joints"]) and set(rest.values()) == {0.0}
    flexed = spinerig.bend((60, 0, 0))
    w = spinerig.corrective_weights(flexed)
    for j, r in zip(flexed["joints"], rig["joints"]):
        lo, hi = r["limits"]["flexion"]
        f0 = r["rest"]["flexion"]
        expect = max(0.0, j["flexion"] - f0) / (hi - f0)
        assert abs(w[f"flex_{j['name']}"] - expect) < 1e-6
        assert w[f"ext_{j['name']}"] == 0
    assert any(v > 0.1 for v in w.values())
    named = spinerig.pose_mapping([[j["flexion"], j["axial"], j["lateral"]] for j in flexed["joints"]])
    assert spinerig.corrective_weights(named) == w


def test_relax_shapes_weigh_one_at_their_example_pose_and_zero_at_rest():
    shapes = ["relax_p10_p40_m20", "relax_p10_m40_p20", "flex_T1_T2"]
    rig = spinerig.rig("male-95")
    rest = spinerig.pose_mapping([[j["rest"][d] for d in ("flexion", "axial", "lateral")] for j in rig["joints"]], rig="male-95")
    w = spinerig.corrective_weights(rest, rig="male-95", shapes=shapes)
    assert w["relax_p10_p40_m20"] == 0 and w["relax_p10_m40_p20"] == 0
    at = spinerig.bend((10, 40, -20), rig="male-95")
    w = spinerig.corrective_weights(at, rig="male-95", shapes=shapes)
    assert abs(w["relax_p10_p40_m20"] - 1) < 1e-4 and w["relax_p10_m40_p20"] < 1e-4
    assert "relax_p10_p40_m20" not in spinerig.corrective_weights(at, rig="male-95")


def test_typed_package():
    pkg = pathlib.Path(spinerig.__file__).parent
    assert (pkg / "py.typed").exists()
    stub = (pkg / "__init__.pyi").read_text()
    for fn in ("bend", "rig", "bake", "pose", "play", "corrective_weights"):
        assert f"def {fn}(" in stub
        assert getattr(spinerig, fn).__doc__


def readme_blocks(lang):
    """Every ```lang block of the README, with the marker comment before it (or None)."""
    text = (ROOT / "README.md").read_text()
    return [(m.group(1), m.group(2)) for m in re.finditer(rf"(?:<!-- ([\w-]+) -->\s*)?```{lang}\n(.*?)```", text, re.S)]


def test_readme_python_snippets_parse():
    import ast
    import textwrap

    blocks = readme_blocks("python")
    assert {"python-module", "blender-usd-fps"} <= {marker for marker, _ in blocks}
    for marker, code in blocks:
        ast.parse(textwrap.dedent(code), filename=f"README.md ({marker})")


def test_readme_module_snippet_runs(tmp_path, monkeypatch):
    import textwrap

    code = next(code for marker, code in readme_blocks("python") if marker == "python-module")
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(textwrap.dedent(code), "README.md (python-module)", "exec"), scope)
    assert scope["r"]["sum"]["flexion"] == pytest.approx(-52, abs=0.01)
    for name in ("clips.glb", "clips.usda", "fig1.glb"):
        assert (tmp_path / name).stat().st_size > 1000
