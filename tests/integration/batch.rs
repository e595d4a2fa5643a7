//! `spinerig batch`: expansion, predictable names, byte-identical reruns, shards, partial failure.

use std::path::Path;

use spinerig::batch::{Manifest, Shard, shard};

use crate::common::{run, run_ok};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn batch_writes_one_asset_per_job_with_predictable_names_byte_identically() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(
        dir.path(),
        "m.json",
        r#"{"rigs": ["female-5", "male-95"], "statures": [1.6, 1.8], "clips": ["breathing"], "formats": ["glb", "usda"], "fps": 10,
            "entries": [{"name": "both", "rig": "adult-average", "clips": ["breathing", "circle"]}]}"#,
    );
    let out1 = dir.path().join("a");
    let out2 = dir.path().join("b");
    run_ok(&["batch", &m, "-o", out1.to_str().unwrap(), "--quiet"]);
    run_ok(&["batch", &m, "-o", out2.to_str().unwrap(), "--quiet", "--jobs", "1"]);
    let names = listing(&out1);
    assert_eq!(names.len(), 2 * 2 * 2 + 1, "{names:?}");
    assert!(names.contains(&"female-5-s1600-breathing.glb".to_string()), "{names:?}");
    assert!(names.contains(&"male-95-s1800-breathing.usda".to_string()), "{names:?}");
    assert!(names.contains(&"both.glb".to_string()));
    assert_eq!(names, listing(&out2));
    for n in &names {
        let a = std::fs::read(out1.join(n)).unwrap();
        let b = std::fs::read(out2.join(n)).unwrap();
        assert!(a == b, "{n} differs between runs");
    }
    // A stature really scales the body: the taller asset is larger in its POSITION bounds.
    let short = gltf::Gltf::open(out1.join("male-95-s1600-breathing.glb")).unwrap();
    let tall = gltf::Gltf::open(out1.join("male-95-s1800-breathing.glb")).unwrap();
    let height = |g: &gltf::Gltf| {
        let p = g.meshes().next().unwrap().primitives().next().unwrap();
        let b = p.bounding_box();
        b.max[1] - b.min[1]
    };
    assert!(height(&tall) > height(&short) * 1.1);
    assert_eq!(tall.animations().count(), 1);
    let both = gltf::Gltf::open(out1.join("both.glb")).unwrap();
    assert_eq!(both.animations().count(), 2);
}

#[test]
fn one_bad_entry_fails_alone_and_the_exit_code_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(
        dir.path(),
        "m.json",
        r#"{"fps": 10, "entries": [{"name": "good", "clips": ["breathing"]}, {"name": "bad", "rig": "no-such-rig", "clips": ["breathing"]},
            {"name": "badclip", "clips": ["no-such-clip"]}, {"name": "good2", "rig": "female-5"}]}"#,
    );
    let out = dir.path().join("o");
    let r = run(&["batch", &m, "-o", out.to_str().unwrap(), "--quiet"]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("entries[1]") && err.contains("no-such-rig"), "{err}");
    assert!(err.contains("entries[2]") && err.contains("no-such-clip"), "{err}");
    assert!(err.contains("2 failed"), "{err}");
    assert!(!err.contains("panicked"));
    assert_eq!(listing(&out), vec!["good.glb".to_string(), "good2.glb".to_string()]);
}

#[test]
fn shards_partition_the_jobs() {
    let m: Manifest =
        serde_json::from_str(r#"{"rigs": ["adult-average"], "statures": {"from": 1.5, "to": 1.9, "count": 11}, "clips": ["breathing", "roll"]}"#).unwrap();
    let all = m.jobs("m.json").unwrap();
    assert_eq!(all.len(), 22);
    let mut seen = Vec::new();
    for k in 1..=4 {
        let part = shard(all.clone(), Some(Shard { index: k, count: 4 }));
        assert!(part.len() == 5 || part.len() == 6);
        seen.extend(part.into_iter().map(|j| j.file));
    }
    seen.sort();
    let mut expect: Vec<String> = all.into_iter().map(|j| j.file).collect();
    expect.sort();
    assert_eq!(seen, expect);
    assert!("0/3".parse::<Shard>().is_err() && "4/3".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err());
}

/// `weights` is a matrix axis like `statures` (their cross product), named `-w{kg}`; a heavier body (the
/// torso asset, whose sections are the rig's measurements) is wider in its POSITION bounds at the same
/// stature; a weight the rig's sample lacks fails that job alone.
#[test]
fn weights_cross_statures_and_widen_the_body() {
    let m: Manifest =
        serde_json::from_str(r#"{"rigs": ["male-95"], "statures": [1.7, 1.9], "weights": {"from": 60, "to": 110, "count": 3}, "clips": ["breathing"]}"#)
            .unwrap();
    let jobs = m.jobs("m.json").unwrap();
    let files: Vec<&str> = jobs.iter().map(|j| j.file.as_str()).collect();
    assert_eq!(
        files,
        [
            "male-95-s1700-w60-breathing.glb",
            "male-95-s1700-w85-breathing.glb",
            "male-95-s1700-w110-breathing.glb",
            "male-95-s1900-w60-breathing.glb",
            "male-95-s1900-w85-breathing.glb",
            "male-95-s1900-w110-breathing.glb"
        ]
    );
    assert_eq!(jobs[4].weight, Some(85.0));
    assert!(jobs[4].origin.contains("weights[1]"), "{}", jobs[4].origin);
    let dir = tempfile::tempdir().unwrap();
    let mf = write(
        dir.path(),
        "w.json",
        r#"{"fps": 5, "body": "torso", "entries": [{"name": "light", "rig": "male-95", "weight": 65}, {"name": "heavy", "rig": "male-95", "weight": 120},
            {"name": "absurd", "rig": "male-95", "weight": 250}]}"#,
    );
    let out = dir.path().join("o");
    let r = run(&["batch", &mf, "-o", out.to_str().unwrap(), "--quiet"]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("entries[2]") && err.contains("250 kg"), "{err}");
    assert_eq!(listing(&out), vec!["heavy.glb".to_string(), "light.glb".to_string()]);
    // The torso (cut at the neck, the shoulders and the hip joints, which MakeHuman's weight shapes move
    // by a few centimetres) is wider and deeper when heavier, its height about the same; its arms' cuts
    // sever even the heavy arm (no arm left hanging: the width stays within the shoulders').
    let extent = |n: &str| {
        let g = gltf::Gltf::open(out.join(n)).unwrap();
        let b = g.meshes().next().unwrap().primitives().next().unwrap().bounding_box();
        (b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2])
    };
    let (light_w, light_h, light_d) = extent("light.glb");
    let (heavy_w, heavy_h, heavy_d) = extent("heavy.glb");
    assert!(heavy_w > light_w * 1.05 && heavy_w < 0.8, "{light_w} vs {heavy_w}");
    assert!(heavy_d > light_d * 1.2, "{light_d} vs {heavy_d}");
    assert!((heavy_h - light_h).abs() < 0.1 * light_h, "{light_h} vs {heavy_h}");
}

#[test]
fn manifest_coupling_switches_every_clip_move_and_off_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let clip = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/clips/side-bend-coupled.json");
    let c = clip.to_str().unwrap();
    let plain = write(dir.path(), "p.json", &format!(r#"{{"rigs": ["adult-average"], "clips": ["{c}", "circle"], "fps": 5}}"#));
    let off = write(dir.path(), "o.json", &format!(r#"{{"rigs": ["adult-average"], "clips": ["{c}", "circle"], "fps": 5, "coupling": "off"}}"#));
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_ok(&["batch", &plain, "-o", a.to_str().unwrap(), "--quiet"]);
    run_ok(&["batch", &off, "-o", b.to_str().unwrap(), "--quiet"]);
    let names = listing(&a);
    assert_eq!(names, listing(&b));
    let circle = names.iter().find(|n| n.contains("circle")).unwrap();
    assert!(std::fs::read(a.join(circle)).unwrap() == std::fs::read(b.join(circle)).unwrap(), "circle changed with coupling off");
    let side = names.iter().find(|n| n.contains("side-bend")).unwrap();
    assert!(std::fs::read(a.join(side)).unwrap() != std::fs::read(b.join(side)).unwrap(), "the clip's own coupling is overridden by the manifest's off");
    let bad = write(dir.path(), "x.json", r#"{"rigs": ["adult-average"], "clips": ["circle"], "coupling": "maybe"}"#);
    let out = run(&["batch", &bad, "-o", dir.path().join("x").to_str().unwrap(), "--quiet"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("coupling"));
}

/// Jobs of one rig share a body built once: every file is the one `bake` writes for that rig and
/// clip alone (which builds its own body), and a bad clip among them fails alone.
#[test]
fn jobs_sharing_a_body_write_what_bake_writes_alone() {
    let dir = tempfile::tempdir().unwrap();
    let bad = write(dir.path(), "bad.json", "{ not a clip");
    let m =
        write(dir.path(), "m.json", &format!(r#"{{"rigs": ["female-5"], "clips": ["{bad}", "breathing", "circle"], "formats": ["glb", "usda"], "fps": 10}}"#));
    let out = dir.path().join("out");
    let o = run(&["batch", &m, "-o", out.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success(), "the bad clip fails its jobs");
    for clip in ["breathing", "circle"] {
        for fmt in ["glb", "usda"] {
            let alone = dir.path().join(format!("{clip}.{fmt}"));
            run_ok(&["bake", clip, "--rig", "female-5", "--fps", "10", "--quiet", "-o", alone.to_str().unwrap()]);
            let name = format!("female-5-{clip}.{fmt}");
            assert!(std::fs::read(out.join(&name)).unwrap() == std::fs::read(&alone).unwrap(), "{name} differs from bake's");
        }
    }
    assert_eq!(listing(&out).len(), 4, "{:?}", listing(&out));
}

/// With `anchor_spacing`, a stature on an anchor gets the body built there (the file byte-identical to
/// the exact batch's) and one between anchors the blend of theirs: close to the body built at that
/// stature (0.1 mm in the mesh, 1 mm in the bones), its morphs the same names.
#[test]
fn anchored_statures_blend_the_bodies_of_their_anchors() {
    use spinerig::asset::{Body, BodyKind};
    use spinerig::torso::SkinMode;
    let rig = spinerig::rig::Rig::resolve("female-5").unwrap();
    let own = rig.anthropometry.stature;
    let (h, t) = (0.02, 0.35);
    let between = own + t * h;
    let dir = tempfile::tempdir().unwrap();
    let statures = format!("[{own}, {between}, {}]", own + h);
    let exact = write(dir.path(), "exact.json", &format!(r#"{{"rigs": ["female-5"], "statures": {statures}, "clips": ["breathing"], "fps": 10}}"#));
    let anchored = write(
        dir.path(),
        "anchored.json",
        &format!(r#"{{"rigs": ["female-5"], "statures": {statures}, "clips": ["breathing"], "fps": 10, "anchor_spacing": {h}}}"#),
    );
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_ok(&["batch", &exact, "-o", a.to_str().unwrap(), "--quiet"]);
    run_ok(&["batch", &anchored, "-o", b.to_str().unwrap(), "--quiet"]);
    let names = listing(&a);
    assert_eq!(names, listing(&b));
    assert_eq!(names.len(), 3, "{names:?}");
    let same: Vec<bool> = names.iter().map(|n| std::fs::read(a.join(n)).unwrap() == std::fs::read(b.join(n)).unwrap()).collect();
    // Names sort by stature: the anchors' files are the exact ones, the blend's is not.
    assert_eq!(same, [true, false, true], "{names:?}");

    let body = |s: f64| Body::build(&rig.with_body(Some(s), None, "f").unwrap(), SkinMode::Smooth, BodyKind::Figure).unwrap();
    let (lo, hi, mid) = (body(own), body(own + h), body(between));
    let blend = Body::between(&lo, &hi, t).unwrap();
    let worst = |p: &[glam::Vec3], q: &[glam::Vec3]| p.iter().zip(q).map(|(a, b)| (*a - *b).length()).fold(0.0f32, f32::max);
    let apart = worst(&lo.torso.positions, &hi.torso.positions);
    let error = worst(&blend.torso.positions, &mid.torso.positions);
    assert!(apart > 0.005, "the anchors' bodies differ by {apart} m");
    assert!(error < 1e-4, "the blend is {error} m from the body built at its stature");
    let bones = blend.skeleton.offsets.iter().zip(&mid.skeleton.offsets).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    assert!(bones < 1e-3, "a bone of the blend is {bones} m from the built body's");
    let names = |b: &Body| b.morphs.iter().map(|m| m.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&blend), names(&mid));
    for w in &blend.torso.weights {
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{w:?}");
    }
    assert!(Body::between(&lo, &hi, 0.0).unwrap().torso.positions == lo.torso.positions);
    assert!(Body::between(&lo, &hi, 1.0).unwrap().torso.positions == hi.torso.positions);
}

#[test]
fn anchor_spacing_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    for (extra, says) in [(r#""anchor_spacing": 0.5"#, "anchor_spacing"), (r#""anchor_spacing": 0.02, "skin": "slices""#, "smooth skin only")] {
        let m = write(dir.path(), "m.json", &format!(r#"{{"rigs": ["female-5"], "statures": [1.6], "clips": ["breathing"], {extra}}}"#));
        let o = run(&["batch", &m, "-o", dir.path().join("out").to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says) && err.contains("m.json"), "{err}");
    }
}
