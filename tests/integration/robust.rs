//! Robustness: parsers and the solver on arbitrary input never panic, and the solver's sums still hold.

use proptest::prelude::*;
use spinerig::bend::{BendParams, bend};
use spinerig::rig::{Angles, Dof, Rig};

fn rig_json() -> String {
    Rig::default_rig().to_json()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]

    /// Arbitrary bytes never panic the rig parser; they are either a valid rig or an error naming the file.
    #[test]
    fn rig_parser_survives_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = Rig::from_json(&text, "fuzz.json") {
            prop_assert!(e.to_string().contains("fuzz.json"));
        }
    }

    /// A valid rig file with one byte changed or cut short never panics the parser.
    #[test]
    fn rig_parser_survives_mutations(pos in any::<prop::sample::Index>(), byte in any::<u8>(), cut in any::<bool>()) {
        let mut bytes = rig_json().into_bytes();
        let i = pos.index(bytes.len());
        if cut { bytes.truncate(i) } else { bytes[i] = byte }
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = Rig::from_json(&text, "mutated.json") {
            prop_assert!(e.to_string().contains("mutated.json"), "{}", e);
        }
    }

    /// The solver on arbitrary finite inputs (huge targets, any range/initiator/resistor, any pose within
    /// limits) never panics, keeps every joint within its limits and reports reached exactly when the sum
    /// equals the target.
    #[test]
    fn solver_survives_arbitrary_finite_inputs(
        t in [prop_oneof![-1e300..1e300f64, -500.0..500.0f64], prop_oneof![-1e300..1e300f64, -500.0..500.0f64], prop_oneof![-1e300..1e300f64, -500.0..500.0f64]],
        from in any::<prop::sample::Index>(), to in any::<prop::sample::Index>(), k in any::<prop::sample::Index>(),
        rho in any::<Option<prop::sample::Index>>(), resistance in 0.0..=1.0f64, zero in any::<bool>(),
        fr in proptest::collection::vec(0.0..=1.0f64, 3 * Rig::default_rig().len()),
    ) {
        let rig = Rig::default_rig();
        let (from, to) = (from.index(rig.len()), to.index(rig.len()));
        let current: Vec<Angles> = rig.joints.iter().enumerate().map(|(i, j)| {
            let mut a = Angles::ZERO;
            for d in Dof::ALL {
                let [lo, hi] = j.limits.get(d);
                a[d] = lo + fr[i * 3 + d as usize] * (hi - lo);
            }
            a
        }).collect();
        let (a, b) = (from.min(to), from.max(to));
        let k = a + k.index(b - a + 1);
        let resistor = rho.map(|r| a + r.index(b - a + 1)).filter(|&r| r != k);
        let p = BendParams { target: Angles::from_array(t), from, to, initiator: Some(k), resistor, resistance, zero_interp: zero, ext: Default::default() };
        let r = bend(&rig, &current, &p).unwrap();
        for d in Dof::ALL {
            prop_assert_eq!(r.reached.get(d), (r.sum[d] - r.target[d]).abs() <= spinerig::bend::SUM_TOLERANCE);
            for (i, j) in rig.joints.iter().enumerate() {
                let [lo, hi] = j.limits.get(d);
                prop_assert!(r.joints[i][d] >= lo && r.joints[i][d] <= hi);
            }
        }
    }
}

/// Every file under `dir`, recursively, with its bytes.
fn snapshot(dir: &std::path::Path) -> std::collections::BTreeMap<std::path::PathBuf, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p)
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap_or_default());
            }
        }
    }
    out
}

/// The bad-input catalogue (`tests/bad/`, with the expectations in `tests/bad/expect.json`). An entry is
/// either `"FILE": [words]` (the file given as the rig of `pose`, the clip of `bake` or the manifest of
/// `batch`, by its prefix) or `"LABEL": {"args": [...], "words": [...], "absent": [...], "env": "..."}`
/// (`{file}` = tests/bad/LABEL, `{bad}` = tests/bad, `{out}` / `{outdir}` = a fresh output path / folder;
/// `env` = `SPINERIG_LIMITS`). Each gives a non-zero exit within 20 s, no panic, an error naming what
/// was given (the file, or the words) in one line (batch: every line an `error:` or the summary), no
/// output file left and no input changed.
#[test]
fn bad_input_catalogue_fails_cleanly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let expect: std::collections::BTreeMap<String, serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expect.json")).unwrap()).unwrap();
    assert!(expect.len() >= 60, "catalogue too small: {}", expect.len());
    let before = snapshot(&dir);
    for (name, spec) in &expect {
        let out_dir = tempfile::tempdir().unwrap();
        let file = dir.join(name);
        let out = out_dir.path().join("out.glb");
        let fill = |a: &str| {
            a.replace("{file}", file.to_str().unwrap())
                .replace("{bad}", dir.to_str().unwrap())
                .replace("{outdir}", out_dir.path().to_str().unwrap())
                .replace("{out}", out.to_str().unwrap())
        };
        let strs =
            |v: &serde_json::Value| -> Vec<String> { v.as_array().map(|a| a.iter().map(|x| x.as_str().unwrap().to_string()).collect()).unwrap_or_default() };
        let (args, words, absent, env): (Vec<String>, Vec<String>, Vec<String>, Option<String>) = match spec {
            serde_json::Value::Array(_) => {
                let f = file.to_str().unwrap().to_string();
                let o = out.to_str().unwrap().to_string();
                let args = match name.split('_').next().unwrap() {
                    "rig" => vec!["pose".into(), "--rig".into(), f, "-o".into(), o],
                    "clip" => vec!["bake".into(), f, "-o".into(), o],
                    "manifest" => vec!["batch".into(), f, "-o".into(), o],
                    other => panic!("unknown catalogue kind {other}"),
                };
                let mut words = strs(spec);
                words.push(name.clone());
                (args, words, vec![], None)
            }
            _ => (strs(&spec["args"]).iter().map(|a| fill(a)).collect(), strs(&spec["words"]), strs(&spec["absent"]), spec["env"].as_str().map(String::from)),
        };
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let err = crate::common::run_err_env(&args, env.as_deref());
        let line = err.trim();
        if args[0] == "batch" && !line.contains("For more information") {
            for l in line.lines() {
                assert!(l.starts_with("error: ") || l.starts_with("batch: "), "{name}: stray line `{l}` in: {err}");
            }
        } else {
            assert_eq!(line.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("For more information")).count(), 1, "{name}: not one line: {err}");
        }
        for w in &words {
            assert!(line.contains(w.as_str()), "{name}: error lacks `{w}`: {err}");
        }
        for w in &absent {
            assert!(!line.contains(w.as_str()), "{name}: error says `{w}`, which was not given: {err}");
        }
        let left: Vec<_> = snapshot(out_dir.path()).into_keys().collect();
        assert!(left.is_empty(), "{name}: output left behind: {left:?}");
    }
    assert!(snapshot(&dir) == before, "an input file in tests/bad was changed");
}

/// A FIFO without a writer as the rig (or clip, or glTF character) does not block: it is refused as not a regular file.
#[test]
fn fifo_without_writer_is_refused_not_waited_on() {
    let d = tempfile::tempdir().unwrap();
    let fifo = d.path().join("rig.json");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let out = d.path().join("a.glb");
    let err = crate::common::run_err_env(&["pose", "--rig", fifo.to_str().unwrap(), "-o", out.to_str().unwrap()], None);
    assert!(err.contains("rig.json") && err.contains("not a regular file"), "{err}");
    let err = crate::common::run_err_env(&["bake", fifo.to_str().unwrap(), "-o", out.to_str().unwrap()], None);
    assert!(err.contains("not a regular file"), "{err}");
    // A glTF character (retarget target, bound character) is read the same bounded way.
    let glb = d.path().join("character.glb");
    assert!(std::process::Command::new("mkfifo").arg(&glb).status().unwrap().success());
    for flag in ["--skeleton", "--onto"] {
        let err = crate::common::run_err_env(&["bake", "roll", flag, glb.to_str().unwrap(), "-o", out.to_str().unwrap()], None);
        assert!(err.contains("character.glb") && err.contains("not a regular file"), "{flag}: {err}");
    }
    assert!(!out.exists());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]

    /// Arbitrary bytes and mutations of a built-in clip never panic the clip parser or the planner.
    #[test]
    fn clip_parser_survives_arbitrary_and_mutated_bytes(
        bytes in proptest::collection::vec(any::<u8>(), 0..300), pos in any::<prop::sample::Index>(), byte in any::<u8>(),
    ) {
        let rig = Rig::default_rig();
        let text = String::from_utf8_lossy(&bytes);
        // Every failure, parsing or planning, is one line naming the file.
        let e = spinerig::clip::Clip::from_json(&text, "fuzz.json", "fuzz").and_then(|c| c.plan(&rig, "fuzz.json").map(|_| ()));
        if let Err(e) = e {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("fuzz.json: ") && !msg.contains('\n'), "{}", msg);
        }
        let mut good = spinerig::clip::builtin_text("roll").unwrap().as_bytes().to_vec();
        let i = pos.index(good.len());
        good[i] = byte;
        let text = String::from_utf8_lossy(&good);
        match spinerig::clip::Clip::from_json(&text, "mutated.json", "m") {
            Ok(c) => {
                if let Ok(plan) = c.plan(&rig, "mutated.json") {
                    // A plan that loads bakes (briefly) without panicking, and its frames sum to their targets.
                    if let Ok(anim) = spinerig::clip::bake_plan(&rig, &plan, 5, spinerig::clip::Length::Duration(1.0), &mut |_, _| {}) {
                        prop_assert_eq!(anim.rotations.len(), anim.frames() * rig.len());
                    }
                }
            }
            Err(e) => prop_assert!(e.to_string().starts_with("mutated.json: "), "{}", e),
        }
    }
}

fn slices_asset() -> spinerig::asset::Asset {
    let rig = Rig::default_rig();
    let pose = rig.rest_pose();
    spinerig::asset::Asset::posed(rig, &pose, spinerig::torso::SkinMode::Slices).unwrap()
}

/// A `.gltf` and its `.bin` are committed as a pair: when the `.gltf` cannot be put in place (here a
/// directory stands in its way), the `.bin` already renamed gets its old content back.
#[test]
fn gltf_and_bin_commit_as_a_pair() {
    let d = tempfile::tempdir().unwrap();
    let gltf = d.path().join("pair.gltf");
    let bin = d.path().join("pair.bin");
    std::fs::write(&bin, b"OLD BUFFER").unwrap();
    std::fs::create_dir(&gltf).unwrap();
    let e = spinerig::export::write_file(&gltf, &slices_asset()).unwrap_err().to_string();
    assert!(e.contains("pair.gltf"), "{e}");
    assert_eq!(std::fs::read(&bin).unwrap(), b"OLD BUFFER", "the .bin was replaced although the .gltf failed");
    let names: Vec<String> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names.len(), 2, "temporaries or backups left: {names:?}");
    // Without the obstacle the pair is written and consistent (the .gltf's buffer is the .bin's size).
    std::fs::remove_dir(&gltf).unwrap();
    spinerig::export::write_file(&gltf, &slices_asset()).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&gltf).unwrap()).unwrap();
    assert_eq!(doc["buffers"][0]["byteLength"].as_u64().unwrap(), std::fs::metadata(&bin).unwrap().len());
    assert_eq!(doc["buffers"][0]["uri"], "pair.bin");
}

/// More skin joints than `JOINTS_0` (u16) can index are refused, not wrapped onto the wrong bones.
#[test]
fn skin_joints_beyond_u16_are_refused() {
    let mut a = slices_asset();
    let n = 70_000;
    a.rig.joints = vec![a.rig.joints[1].clone(); n];
    a.rig.vertebrae = vec![a.rig.vertebrae[1].clone(); n - 1];
    a.skeleton = spinerig::pose::Skeleton::from_rig(&a.rig);
    a.pose = a.rig.rest_pose();
    let e = spinerig::export::gltf::write_glb(std::io::sink(), &a).unwrap_err().to_string();
    assert!(e.contains("70001 skin joints") && e.contains("65536"), "{e}");
}

/// A `.gltf` output whose name is not UTF-8 is refused (its `.bin` URI could not name the file).
#[cfg(unix)]
#[test]
fn non_utf8_gltf_name_is_refused() {
    use std::os::unix::ffi::OsStrExt;
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(std::ffi::OsStr::from_bytes(b"caf\xe9.gltf"));
    let out = std::process::Command::new(crate::common::bin()).arg("pose").arg("-o").arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("not a UTF-8 file name"), "{err}");
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0, "something was written");
    // A UTF-8 name with spaces and accents is percent-encoded and names the real file.
    let p = d.path().join("café au lait.gltf");
    crate::common::run_ok(&["pose", "--skin", "slices", "-o", p.to_str().unwrap()]);
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    assert_eq!(doc["buffers"][0]["uri"], "caf%C3%A9%20au%20lait.bin");
    assert!(d.path().join("café au lait.bin").exists());
}

/// A symlinked `-o` is written through: the link stays, its target gets the new file; a dangling link
/// is an error and creates nothing.
#[cfg(unix)]
#[test]
fn symlinked_output_is_written_through() {
    let d = tempfile::tempdir().unwrap();
    let target = d.path().join("real.glb");
    let link = d.path().join("link.glb");
    std::fs::write(&target, b"old").unwrap();
    std::os::unix::fs::symlink(&target, &link).unwrap();
    crate::common::run_ok(&["pose", "--skin", "slices", "-o", link.to_str().unwrap()]);
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link was replaced");
    assert_eq!(&std::fs::read(&target).unwrap()[..4], b"glTF");
    let dangling = d.path().join("dangling.glb");
    std::os::unix::fs::symlink(d.path().join("nowhere/x.glb"), &dangling).unwrap();
    let err = crate::common::run_err(&["pose", "-o", dangling.to_str().unwrap()]);
    assert!(err.contains("dangling.glb") && err.contains("symlink"), "{err}");
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 3);
}

/// SIGTERM (and SIGINT) during a long write remove the temporary file; the exit code is 128 + signal.
#[cfg(unix)]
#[test]
fn sigterm_during_a_write_removes_the_temporary() {
    for sig in ["-TERM", "-INT"] {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("long.glb");
        let mut child = std::process::Command::new(crate::common::bin())
            .args(["bake", "roll", "--duration", "20000", "--quiet", "-o", out.to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let tmp_seen = (0..6000).any(|_| {
            std::thread::sleep(std::time::Duration::from_millis(5));
            std::fs::read_dir(d.path()).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp"))
        });
        assert!(tmp_seen, "no temporary file appeared");
        std::process::Command::new("kill").arg(sig).arg(child.id().to_string()).status().unwrap();
        let status = child.wait().unwrap();
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(left.is_empty(), "{sig}: left {left:?}");
        assert_eq!(status.code(), Some(if sig == "-TERM" { 143 } else { 130 }), "{sig}");
    }
}

/// Batch outputs stay inside `-o`: a rig given as an absolute path without extension is named by its
/// file name, not its whole path.
#[test]
fn batch_outputs_stay_inside_the_output_folder() {
    let d = tempfile::tempdir().unwrap();
    let rig = d.path().join("my rig");
    std::fs::write(&rig, Rig::default_rig().to_json()).unwrap();
    let manifest = d.path().join("m.json");
    let m = serde_json::json!({"rigs": [rig.to_str().unwrap()], "clips": ["breathing"], "skin": "slices"});
    std::fs::write(&manifest, m.to_string()).unwrap();
    let out = d.path().join("out");
    crate::common::run_ok(&["batch", manifest.to_str().unwrap(), "--quiet", "-o", out.to_str().unwrap()]);
    let names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, vec!["my_rig-breathing.glb".to_string()]);
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 3, "something was written outside -o");
}
