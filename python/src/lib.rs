//! `import spinerig`: the spinerig library for Python (PyO3, abi3 for CPython ≥ 3.11).
//!
//! Every function takes what the command line takes (degrees, joint names or indices, built-in rig
//! and clip names or file paths) and returns plain Python data shaped like the CLI's JSON. Errors are
//! raised as `spinerig.Error` (a `ValueError`) carrying the library's one-sentence message. The typed
//! signatures live in `spinerig.pyi` beside this crate.

use std::path::PathBuf;

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;
use spinerig::asset::{Asset, BodyKind};
use spinerig::clip::{self, Clip, Length};
use spinerig::error::{FieldPath, Problem, Source};
use spinerig::export::{self, Format};
use spinerig::pose::{PoseDoc, name_angles};
use spinerig::torso::SkinMode;
use spinerig::{Angles, BendSpec, Rig, bend as solve};

create_exception!(spinerig, Error, PyValueError, "A spinerig input is wrong; the message names the file or argument, the field and the fix.");

/// Turns a library error into `spinerig.Error` with the sentences the CLI prints; the arguments the
/// library names are worded as this module's keywords (`from` → `from_`) under `spinerig`.
fn err(e: spinerig::Error) -> PyErr {
    match e {
        spinerig::Error::Invalid { input: Source::Arguments, problems } => {
            let keyword = |p: &str| if p == "from" { "from_".to_string() } else { p.to_string() };
            let problems = problems.into_iter().map(|p| Problem { path: FieldPath::from(keyword(p.path.as_str())), ..p }).collect();
            Error::new_err(spinerig::Error::Invalid { input: Source::File("spinerig".into()), problems }.to_string())
        }
        e => Error::new_err(e.to_string()),
    }
}

/// `spinerig.Error` with a message of our own.
fn invalid(field: &str, problem: impl std::fmt::Display) -> PyErr {
    Error::new_err(format!("spinerig: `{field}` {problem}"))
}

/// A JSON value as Python data (dict, list, float, int, bool, str, None).
fn to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match n.as_i64() {
            Some(i) if !n.is_f64() => i.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a.iter().map(|x| to_py(py, x)).collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// Python data (a mapping such as `bend()` returns) as JSON text, through the `json` module.
fn json_text(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let json = obj.py().import("json")?;
    json.call_method1("dumps", (obj,))?.extract()
}

/// A path-like or string argument.
fn path_of(obj: &Bound<'_, PyAny>) -> PyResult<Option<PathBuf>> {
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Ok(Some(p));
    }
    Ok(None)
}

/// Resolves `rig=`: a built-in name, a rig file's path, or a rig mapping (as `rig()` returns).
fn load_rig(obj: &Bound<'_, PyAny>) -> PyResult<Rig> {
    if let Ok(s) = obj.extract::<String>() {
        return Rig::resolve(&s).map_err(err);
    }
    if let Some(p) = path_of(obj)? {
        return Rig::resolve(&p.to_string_lossy()).map_err(err);
    }
    if obj.is_instance_of::<PyDict>() {
        return Rig::from_json(&json_text(obj)?, "rig mapping").map_err(err);
    }
    Err(invalid("rig", "must be a built-in rig name, a rig file's path or a rig mapping"))
}

/// A joint argument (name or index) as the text the CLI takes.
fn joint_arg(obj: Option<&Bound<'_, PyAny>>, field: &str) -> PyResult<Option<String>> {
    let Some(o) = obj else { return Ok(None) };
    if o.is_none() {
        return Ok(None);
    }
    if let Ok(s) = o.extract::<String>() {
        return Ok(Some(s));
    }
    if !o.is_instance_of::<pyo3::types::PyBool>()
        && let Ok(i) = o.extract::<i64>()
    {
        return Ok(Some(i.to_string()));
    }
    Err(invalid(field, "must be a joint name (str) or index (int)"))
}

/// Three finite degrees (F, A, L) from a sequence or a mapping with flexion/axial/lateral.
fn angles_arg(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Angles> {
    let v: [f64; 3] = if obj.is_instance_of::<PyDict>() {
        let d = obj.cast::<PyDict>()?;
        let get = |k: &str| -> PyResult<f64> {
            d.get_item(k)?.ok_or_else(|| invalid(field, format!("lacks `{k}`; give flexion, axial and lateral in degrees")))?.extract()
        };
        [get("flexion")?, get("axial")?, get("lateral")?]
    } else {
        let v: Vec<f64> = obj.extract().map_err(|_| invalid(field, "must be three degrees (F, A, L) such as (-52, 58, -7)"))?;
        if v.len() != 3 {
            return Err(invalid(field, format!("has {} value(s); give three degrees (F, A, L) such as (-52, 58, -7)", v.len())));
        }
        [v[0], v[1], v[2]]
    };
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(invalid(field, format!("holds {x}, not a finite number of degrees")));
    }
    Ok(Angles::from_array(v))
}

/// `current=`: None (rest), a pose mapping (what `bend()` returns) or a pose file's path.
fn current_arg(obj: Option<&Bound<'_, PyAny>>, rig: &Rig) -> PyResult<Vec<Angles>> {
    let Some(o) = obj.filter(|o| !o.is_none()) else { return Ok(rig.rest_pose()) };
    if o.is_instance_of::<PyDict>() {
        return PoseDoc::read_angles(&json_text(o)?, "current", rig).map_err(err);
    }
    let Some(p) = path_of(o)? else { return Err(invalid("current", "must be a pose mapping (as bend() returns) or a pose file's path")) };
    let text = spinerig::io::read_text(&p).map_err(err)?;
    PoseDoc::read_angles(&text, &p.display().to_string(), rig).map_err(err)
}

/// The bend options shared by `bend()` and `pose()`.
struct BendOptions<'a, 'py> {
    current: Option<&'a Bound<'py, PyAny>>,
    from: Option<&'a Bound<'py, PyAny>>,
    to: Option<&'a Bound<'py, PyAny>>,
    initiator: Option<&'a Bound<'py, PyAny>>,
    resistor: Option<&'a Bound<'py, PyAny>>,
    resistance: Option<f64>,
    zero_interp: bool,
    ext: spinerig::bend::ExtensionSpec,
}

impl BendOptions<'_, '_> {
    fn solve(&self, rig: &Rig, target: Angles) -> PyResult<spinerig::BendResult> {
        let current = current_arg(self.current, rig)?;
        let spec = BendSpec {
            from: joint_arg(self.from, "from_")?,
            to: joint_arg(self.to, "to")?,
            initiator: joint_arg(self.initiator, "initiator")?,
            resistor: joint_arg(self.resistor, "resistor")?,
            resistance: self.resistance,
            zero_interp: Some(self.zero_interp),
            ext: self.ext,
        };
        let params = spec.resolve(rig, target, Source::Arguments, &FieldPath::root()).map_err(err)?;
        solve(rig, &current, &params).map_err(err)
    }
}

/// Bends the spine of `rig` towards `target` (the sums of the joint angles, degrees) and returns the
/// mapping `spinerig bend --json` prints: target, sum, reached, joints.
#[pyfunction]
#[pyo3(signature = (target, rig = None, *, current = None, from_ = None, to = None, initiator = None, resistor = None, resistance = None, zero_interp = true, coupling = false, coupled_limits = false))]
#[allow(clippy::too_many_arguments)]
fn bend<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    rig: Option<&Bound<'py, PyAny>>,
    current: Option<&Bound<'py, PyAny>>,
    from_: Option<&Bound<'py, PyAny>>,
    to: Option<&Bound<'py, PyAny>>,
    initiator: Option<&Bound<'py, PyAny>>,
    resistor: Option<&Bound<'py, PyAny>>,
    resistance: Option<f64>,
    zero_interp: bool,
    coupling: bool,
    coupled_limits: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let rig = rig_or_default(rig)?;
    let target = angles_arg(target, "target")?;
    let ext = spinerig::bend::ExtensionSpec { coupling: Some(coupling), coupled_limits: Some(coupled_limits) };
    let opts = BendOptions { current, from: from_, to, initiator, resistor, resistance, zero_interp, ext };
    let result = opts.solve(&rig, target)?;
    let doc = serde_json::to_value(PoseDoc::from_bend(&rig, &result)).map_err(|e| invalid("bend", e))?;
    to_py(py, &doc)
}

fn rig_or_default(rig: Option<&Bound<'_, PyAny>>) -> PyResult<Rig> {
    match rig {
        Some(r) if !r.is_none() => load_rig(r),
        _ => Ok(Rig::default_rig()),
    }
}

/// The rig (as [`rig_or_default`]) re-sized to `stature` (metres) and `weight` (kg), as the CLI's
/// `--stature` / `--weight`; unchanged when both are None.
fn sized_rig(rig: Option<&Bound<'_, PyAny>>, stature: Option<f64>, weight: Option<f64>) -> PyResult<Rig> {
    let rig = rig_or_default(rig)?;
    if stature.is_none() && weight.is_none() {
        return Ok(rig);
    }
    let name = rig.name.clone();
    rig.with_body(stature, weight, &name).map_err(|e| invalid("stature", format!("or `weight` cannot size the body: {e}")))
}

/// Loads a rig (built-in name or file path), re-sized to `stature` (m) / `weight` (kg) when given, and
/// returns the mapping `spinerig rig show --json` prints.
#[pyfunction(name = "rig")]
#[pyo3(signature = (rig = None, *, stature = None, weight = None))]
fn rig_show<'py>(py: Python<'py>, rig: Option<&Bound<'py, PyAny>>, stature: Option<f64>, weight: Option<f64>) -> PyResult<Bound<'py, PyAny>> {
    let rig = sized_rig(rig, stature, weight)?;
    let v = serde_json::to_value(&rig).map_err(|e| invalid("rig", e))?;
    to_py(py, &v)
}

/// The run length from `cycles=` / `duration=` (as `bake --cycles` / `--duration`).
fn length_of(cycles: Option<u32>, duration: Option<f64>) -> PyResult<Length> {
    match (cycles, duration) {
        (Some(_), Some(_)) => Err(invalid("cycles", "and `duration` were both given; give one of them")),
        (_, Some(s)) => Ok(Length::Duration(s)),
        (Some(c), None) => Ok(Length::Cycles(c)),
        (None, None) => Ok(Length::Cycles(1)),
    }
}

fn body_of(body: &str) -> PyResult<BodyKind> {
    match body {
        "figure" => Ok(BodyKind::Figure),
        "torso" => Ok(BodyKind::TorsoCut),
        _ => Err(invalid("body", format!("`{body}` is not a body; use \"figure\" or \"torso\""))),
    }
}

fn skin_of(skin: &str) -> PyResult<SkinMode> {
    match skin {
        "smooth" => Ok(SkinMode::Smooth),
        "slices" => Ok(SkinMode::Slices),
        _ => Err(invalid("skin", format!("`{skin}` is not a skin mode; use \"smooth\" or \"slices\""))),
    }
}

/// One or more output paths.
fn outputs(obj: &Bound<'_, PyAny>) -> PyResult<Vec<PathBuf>> {
    let paths: Vec<PathBuf> = if let Some(p) = path_of(obj)? {
        vec![p]
    } else {
        obj.extract().map_err(|_| invalid("output", "must be a path or a list of paths (.glb, .gltf or .usda)"))?
    };
    if paths.is_empty() {
        return Err(invalid("output", "is empty; give at least one .glb, .gltf or .usda path"));
    }
    for p in &paths {
        Format::of(p).map_err(err)?;
    }
    Ok(paths)
}

/// Writes `asset` to every path; returns the files written (a `.gltf` brings its `.bin`).
fn write_all(asset: &Asset, paths: &[PathBuf]) -> PyResult<Vec<String>> {
    let mut written = Vec::new();
    for p in paths {
        export::write_file(p, asset).map_err(err)?;
        match Format::of(p).map_err(err)? {
            Format::Gltf => written.extend(export::gltf::gltf_files(p, asset).map_err(err)?.iter().map(|w| w.display().to_string())),
            _ => written.push(p.display().to_string()),
        }
    }
    Ok(written)
}

/// Clip names or paths: one string or a list.
fn clip_specs(obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if let Some(p) = path_of(obj)? {
        return Ok(vec![p.to_string_lossy().into_owned()]);
    }
    let v: Vec<PathBuf> = obj.extract().map_err(|_| invalid("clips", "must be a clip name or path, or a list of them"))?;
    if v.is_empty() {
        return Err(invalid("clips", "is empty; give at least one clip (breathing, roll, circle or a clip file)"));
    }
    Ok(v.into_iter().map(|p| p.to_string_lossy().into_owned()).collect())
}

/// Bakes clips (built-in names or clip files; one animation each) on `rig` and writes the animated
/// asset to `output` (a path or a list of paths; the format follows the extension), as `spinerig bake`;
/// `stature` (m) and `weight` (kg) re-size the body as `--stature` / `--weight`. Returns the paths written.
#[pyfunction]
#[pyo3(signature = (clips, output, *, rig = None, fps = None, cycles = None, duration = None, skin = "smooth", body = "figure", stature = None, weight = None))]
#[allow(clippy::too_many_arguments)]
fn bake(
    clips: &Bound<'_, PyAny>,
    output: &Bound<'_, PyAny>,
    rig: Option<&Bound<'_, PyAny>>,
    fps: Option<u32>,
    cycles: Option<u32>,
    duration: Option<f64>,
    skin: &str,
    body: &str,
    stature: Option<f64>,
    weight: Option<f64>,
) -> PyResult<Vec<String>> {
    let paths = outputs(output)?;
    let mode = skin_of(skin)?;
    let kind = body_of(body)?;
    let rig = sized_rig(rig, stature, weight)?;
    let len = length_of(cycles, duration)?;
    let mut animations = Vec::new();
    let mut names = std::collections::HashSet::new();
    for spec in clip_specs(clips)? {
        let clip = Clip::resolve(&spec).map_err(err)?;
        let plan = clip.plan(&rig, &clip::source_label(&spec)).map_err(err)?;
        if !names.insert(plan.name.clone()) {
            return Err(invalid("clips", format!("name the clip `{}` twice; every animation in a file needs its own name", plan.name)));
        }
        let fps = fps.unwrap_or_else(|| clip.default_fps());
        animations.push(clip::bake_plan(&rig, &plan, fps, len, &mut |_, _| {}).map_err(err)?);
    }
    let pose = rig.rest_pose();
    let mut asset = Asset::with_body(rig, &pose, mode, kind).map_err(err)?;
    asset.animations = animations;
    write_all(&asset, &paths)
}

/// Writes the posed, rigged asset to `output`, as `spinerig pose`: bent towards `target` with the
/// bend options (those of [`bend`], coupling included), or the `current` (default: rest) pose when
/// `target` is None; `stature` (m) and `weight` (kg) re-size the body. Returns the paths.
#[pyfunction]
#[pyo3(signature = (output, target = None, rig = None, *, current = None, from_ = None, to = None, initiator = None, resistor = None, resistance = None, zero_interp = true, coupling = false, coupled_limits = false, skin = "smooth", body = "figure", stature = None, weight = None))]
#[allow(clippy::too_many_arguments)]
fn pose<'py>(
    output: &Bound<'py, PyAny>,
    target: Option<&Bound<'py, PyAny>>,
    rig: Option<&Bound<'py, PyAny>>,
    current: Option<&Bound<'py, PyAny>>,
    from_: Option<&Bound<'py, PyAny>>,
    to: Option<&Bound<'py, PyAny>>,
    initiator: Option<&Bound<'py, PyAny>>,
    resistor: Option<&Bound<'py, PyAny>>,
    resistance: Option<f64>,
    zero_interp: bool,
    coupling: bool,
    coupled_limits: bool,
    skin: &str,
    body: &str,
    stature: Option<f64>,
    weight: Option<f64>,
) -> PyResult<Vec<String>> {
    let paths = outputs(output)?;
    let mode = skin_of(skin)?;
    let kind = body_of(body)?;
    let rig = sized_rig(rig, stature, weight)?;
    let angles = match target.filter(|t| !t.is_none()) {
        Some(t) => {
            let ext = spinerig::bend::ExtensionSpec { coupling: Some(coupling), coupled_limits: Some(coupled_limits) };
            let opts = BendOptions { current, from: from_, to, initiator, resistor, resistance, zero_interp, ext };
            opts.solve(&rig, angles_arg(t, "target")?)?.joints
        }
        None => current_arg(current, &rig)?,
    };
    let asset = Asset::with_body(rig, &angles, mode, kind).map_err(err)?;
    write_all(&asset, &paths)
}

/// Plays one clip on `rig` and returns every frame's joint angles (degrees, exact solver output):
/// `{"name", "fps", "duration", "joints": [names], "targets": [[F, A, L], …], "frames": [[[f, a, l] per
/// joint] per frame]}`; frame k is at k / fps seconds.
#[pyfunction]
#[pyo3(signature = (clip, rig = None, *, fps = None, cycles = None, duration = None))]
fn play<'py>(
    py: Python<'py>,
    clip: &Bound<'py, PyAny>,
    rig: Option<&Bound<'py, PyAny>>,
    fps: Option<u32>,
    cycles: Option<u32>,
    duration: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let rig = rig_or_default(rig)?;
    let spec = clip_specs(clip)?;
    if spec.len() != 1 {
        return Err(invalid("clip", "must be one clip name or path"));
    }
    let c = Clip::resolve(&spec[0]).map_err(err)?;
    let plan = c.plan(&rig, &clip::source_label(&spec[0])).map_err(err)?;
    let fps = fps.unwrap_or_else(|| c.default_fps());
    let len = length_of(cycles, duration)?;
    let mut targets = Vec::new();
    let mut frames = Vec::new();
    clip::run(&rig, &plan, fps, len, |fr| {
        targets.push(fr.target.to_array());
        frames.push(fr.pose.iter().map(|a| a.to_array()).collect::<Vec<_>>());
        Ok(())
    })
    .map_err(err)?;
    let seconds = (frames.len().saturating_sub(1)) as f64 / fps as f64;
    let v = serde_json::json!({
        "name": plan.name,
        "fps": fps,
        "duration": seconds,
        "joints": rig.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>(),
        "targets": targets,
        "frames": frames,
    });
    to_py(py, &v)
}

/// The corrective shapes' weights (`flex_<J>`, `ext_<J>`, in [0, 1]) of a pose: `joints` is a pose
/// mapping (as `bend()` returns) or a pose file's path. With `shapes` (a mesh's shape names), also the
/// weights of the relax shapes (`relax_<F>_<A>_<L>`) among them, interpolated over those present as the
/// asset does. Returns `{name: weight}` in the asset's order.
#[pyfunction]
#[pyo3(signature = (joints, rig = None, shapes = None))]
fn corrective_weights<'py>(
    py: Python<'py>,
    joints: &Bound<'py, PyAny>,
    rig: Option<&Bound<'py, PyAny>>,
    shapes: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let rig = rig_or_default(rig)?;
    let angles = current_arg(Some(joints), &rig)?;
    let w = spinerig::corrective::weights(&rig, &angles);
    let d = PyDict::new(py);
    for (j, joint) in rig.joints.iter().enumerate() {
        d.set_item(format!("flex_{}", joint.name), w[2 * j])?;
        d.set_item(format!("ext_{}", joint.name), w[2 * j + 1])?;
    }
    let relax: Vec<(String, [f64; 3])> = shapes.unwrap_or_default().into_iter().filter_map(|n| spinerig::relax::example_of(&n).map(|e| (n, e))).collect();
    let examples: Vec<[f64; 3]> = relax.iter().map(|r| r.1).collect();
    let rest = spinerig::relax::sums(&rig.rest_pose());
    for ((name, _), w) in relax.iter().zip(spinerig::relax::weights(rest, spinerig::relax::sums(&angles), &examples)) {
        d.set_item(name, w)?;
    }
    Ok(d)
}

/// Pairs angles with joint names as a pose mapping (`{"joints": [{"name", "flexion", …}]}`).
#[pyfunction]
#[pyo3(signature = (angles, rig = None))]
fn pose_mapping<'py>(py: Python<'py>, angles: Vec<[f64; 3]>, rig: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyAny>> {
    let rig = rig_or_default(rig)?;
    if angles.len() != rig.joints.len() {
        return Err(invalid(
            "angles",
            format!("has {} triples but rig `{}` has {} joints; give one (F, A, L) per joint", angles.len(), rig.name, rig.joints.len()),
        ));
    }
    let a: Vec<Angles> = angles.into_iter().map(Angles::from_array).collect();
    let v = serde_json::json!({ "joints": name_angles(&rig, &a) });
    to_py(py, &v)
}

/// The rig's skeleton, glTF frame (+Y up, metres): `{"names", "parents" (index or None), "offsets"
/// ([x, y, z] in the parent's frame), "rest_rotations" ([w, x, y, z] local, the rest pose), "rest_world"
/// ([w, x, y, z] world rotations), "rest_positions" ([x, y, z] world)}`, nodes `sacrum`, the joints bottom
/// to top, `head`, then (for `body="figure"`) the figure's neck, skull and limb bones: the skeleton the
/// assets of that body carry.
#[pyfunction]
#[pyo3(signature = (rig = None, body = "torso"))]
fn skeleton<'py>(py: Python<'py>, rig: Option<&Bound<'py, PyAny>>, body: &str) -> PyResult<Bound<'py, PyAny>> {
    let rig = rig_or_default(rig)?;
    let skel = match body_of(body)? {
        BodyKind::Torso => spinerig::pose::Skeleton::from_rig(&rig),
        kind => Asset::body(&rig, SkinMode::Smooth, kind).map_err(err)?.0,
    };
    let rest = rig.rest_pose();
    let locals = skel.local_rotations(&rest);
    let world = skel.world(&locals);
    let q = |q: glam::DQuat| [q.w, q.x, q.y, q.z];
    let v = serde_json::json!({
        "names": skel.names,
        "parents": skel.parents,
        "offsets": skel.offsets.iter().map(|o| [o.x, o.y, o.z]).collect::<Vec<_>>(),
        "rest_rotations": locals.iter().map(|r| q(*r)).collect::<Vec<_>>(),
        "rest_world": world.iter().map(|w| q(glam::DQuat::from_mat3(&w.matrix3))).collect::<Vec<_>>(),
        "rest_positions": world.iter().map(|w| [w.translation.x, w.translation.y, w.translation.z]).collect::<Vec<_>>(),
    });
    to_py(py, &v)
}

/// The spinerig module.
#[pymodule]
#[pyo3(name = "spinerig")]
fn spinerig_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BUILTIN_RIGS", spinerig::rig::BUILTIN_RIGS.to_vec())?;
    m.add("BUILTIN_CLIPS", spinerig::clip::BUILTIN_CLIPS.to_vec())?;
    m.add_function(wrap_pyfunction!(bend, m)?)?;
    m.add_function(wrap_pyfunction!(rig_show, m)?)?;
    m.add_function(wrap_pyfunction!(bake, m)?)?;
    m.add_function(wrap_pyfunction!(pose, m)?)?;
    m.add_function(wrap_pyfunction!(play, m)?)?;
    m.add_function(wrap_pyfunction!(corrective_weights, m)?)?;
    m.add_function(wrap_pyfunction!(pose_mapping, m)?)?;
    m.add_function(wrap_pyfunction!(skeleton, m)?)?;
    Ok(())
}
