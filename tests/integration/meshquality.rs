//! Mesh quality of the smooth torso with its corrective shapes over the built-in clips (every frame at
//! 30 fps) and the paper's Figure 1–6 targets, on every built-in rig: no new folds (adjacent triangles
//! turning by more than 120°), no new self-intersecting triangle pairs, volume within ±2 % of bind.

use glam::Vec3;
use spinerig::asset::{Asset, BodyKind};
use spinerig::clip::{self, BUILTIN_CLIPS, Clip, Length};
use spinerig::corrective::{self, FIGURE_TARGETS};
use spinerig::meshcheck::{Baseline, Quality, Region};
use spinerig::pose::rotation_angles;
use spinerig::rig::{Angles, BUILTIN_RIGS, Rig};
use spinerig::torso::{self, SkinMode};
use spinerig::{BendParams, bend};

/// The skinned, morphed torso of `asset` at `pose`, and the same without correctives.
fn posed(asset: &Asset, pose: &[Angles]) -> (Vec<Vec3>, Vec<Vec3>) {
    let bind = asset.skeleton.pose_world(&asset.rig.rest_pose());
    let world = asset.skeleton.pose_world(pose);
    let mut m = asset.torso.clone();
    m.positions = corrective::apply(&asset.torso.positions, &asset.morphs, &asset.morph_weights(pose));
    (torso::skin(&m, &bind, &world), torso::skin(&asset.torso, &bind, &world))
}

fn assert_clean(q: &Quality, what: &str) {
    assert_eq!(q.folds, 0, "{what}: {} new folds (max {:.1}°)", q.folds, q.max_dihedral);
    assert_eq!(q.intersections, 0, "{what}: {} new intersecting triangle pairs", q.intersections);
    assert!(q.volume_change.abs() <= 0.02, "{what}: volume {:+.2} % of bind", 100.0 * q.volume_change);
}

#[test]
fn no_folds_no_intersections_volume_held_over_the_clips_and_figures() {
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let asset = Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
        let base = Baseline::new(&asset.torso.positions, &asset.torso.indices);
        let mut plain_worst: f64 = 0.0;
        let clips: Vec<String> = std::env::var("FIG_CLIPS")
            .map(|s| s.split(',').filter(|c| !c.is_empty()).map(String::from).collect())
            .unwrap_or(BUILTIN_CLIPS.iter().map(|s| s.to_string()).collect());
        for c in &clips {
            let anim = clip::bake(&rig, &Clip::builtin(c).unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
            let (mut worst_dihedral, mut worst_volume) = (0.0f64, 0.0f64);
            for k in 0..anim.frames() {
                let pose: Vec<Angles> = anim.frame(k).iter().map(|q| rotation_angles(q.as_dquat())).collect();
                let (p, plain) = posed(&asset, &pose);
                let q = base.check(&p);
                assert_clean(&q, &format!("{name} {c} at {:.3} s", k as f64 / 30.0));
                worst_dihedral = worst_dihedral.max(q.max_dihedral);
                worst_volume = worst_volume.max(q.volume_change.abs());
                plain_worst = plain_worst.max(base.check(&plain).volume_change.abs());
            }
            println!("{name} {c}: {} frames, max dihedral {worst_dihedral:.1}°, worst volume change {:.2} %", anim.frames(), 100.0 * worst_volume);
        }
        for t in FIGURE_TARGETS {
            let pose = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(t))).unwrap().joints;
            let q = base.check(&posed(&asset, &pose).0);
            println!("{name} {t:?}: {q:?}");
            assert_clean(&q, &format!("{name} at the Figure target {t:?}"));
        }
        // The correctives are what holds the volume: plain skinning loses more than 2 % in the roll.
        assert!(plain_worst > 0.02, "{name}: plain skinning changes the volume by only {:.2} %, so this test proves nothing", 100.0 * plain_worst);
    }
}

/// The measures see the defects they are for: the roll's deepest frame with every corrective pushed to
/// three times its weight crumples the compressed belly.
#[test]
fn the_measures_catch_an_overdriven_belly() {
    let rig = Rig::resolve("male-95").unwrap();
    let asset = Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
    let base = Baseline::new(&asset.torso.positions, &asset.torso.indices);
    let anim = clip::bake(&rig, &Clip::builtin("roll").unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
    let deepest = (0..anim.frames()).max_by(|&a, &b| anim.targets[a].flexion.total_cmp(&anim.targets[b].flexion)).unwrap();
    let pose: Vec<Angles> = anim.frame(deepest).iter().map(|q| rotation_angles(q.as_dquat())).collect();
    let w: Vec<f32> = asset.morph_weights(&pose).iter().map(|w| 3.0 * w).collect();
    let mut m = asset.torso.clone();
    m.positions = corrective::apply(&asset.torso.positions, &asset.morphs, &w);
    let bind = asset.skeleton.pose_world(&rig.rest_pose());
    let q = base.check(&torso::skin(&m, &bind, &asset.skeleton.pose_world(&pose)));
    assert!(q.folds > 0 || q.volume_change > 0.02, "{q:?}");
}

/// A pose to check: its group, frame, joint angles and, when the clip breathes there, its morph weights.
type CheckedPose = (String, usize, Vec<Angles>, Option<Vec<f32>>);

/// One checked pose of the figure: its clip (or `figure N`), frame, new folds, new intersecting pairs
/// and the torso's volume change.
struct Row {
    group: String,
    frame: usize,
    folds: usize,
    intersections: usize,
    volume: f64,
}

/// Every frame of the built-in clips at 30 fps and the six Figure poses of the default figure asset
/// (smooth skin with its correctives) of `name`, checked in parallel. The torso region is the
/// triangles whose three vertices have half or more of their skin on the vertebral chain (arms, legs
/// and head cut off where their own bones take over), closed by a fan at each cut.
fn figure_rows(name: &str) -> Vec<Row> {
    figure_rows_of(&Rig::resolve(name).unwrap(), &BUILTIN_CLIPS, 1)
}

/// As [`figure_rows`] for `rig`, over the clips `clips` at every `every`-th frame (30 fps).
fn figure_rows_of(rig: &Rig, clips: &[&str], every: usize) -> Vec<Row> {
    use rayon::prelude::*;
    let (rig, name) = (rig.clone(), rig.name.clone());
    let asset = Asset::with_body(rig.clone(), &rig.rest_pose(), SkinMode::Smooth, BodyKind::Figure).unwrap();
    let mesh = &asset.torso;
    // Triangles whose vertices all hang wholly from one bone move rigidly: no new crossing among them.
    let base = Baseline::new(&mesh.positions, &mesh.indices).with_rigid_groups(spinerig::relax::rigid_groups(mesh));
    let share = spinerig::breath::torso_share(&asset.skeleton, mesh);
    let region = Region::new(&mesh.positions, &mesh.indices, &share.iter().map(|&s| s >= 0.5).collect::<Vec<_>>());
    assert!(
        region.indices().len() > mesh.indices.len() / 20 && region.loop_count() >= 3,
        "{name}: torso region of {} triangles, {} cuts",
        region.indices().len() / 3,
        region.loop_count()
    );
    let v0 = region.volume(&mesh.positions);
    // Each pose with the morph weights of its key when the clip breathes (the breathing shape grows the
    // torso by design, so the volume is taken with it at rest; folds and crossings with it on).
    let mut poses: Vec<CheckedPose> = Vec::new();
    for &c in clips {
        let anim = clip::bake(&rig, &Clip::builtin(c).unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
        for k in (0..anim.frames()).step_by(every) {
            let breathing = anim.breath.get(k).is_some_and(|&b| b > 0.0).then(|| asset.animation_morph_weights(&anim, k));
            poses.push((c.to_string(), k, anim.frame(k).iter().map(|q| rotation_angles(q.as_dquat())).collect(), breathing));
        }
    }
    for (i, t) in FIGURE_TARGETS.iter().enumerate() {
        poses.push((format!("figure {}", i + 1), 0, bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(*t))).unwrap().joints, None));
    }
    let bind = asset.skeleton.pose_world(&rig.rest_pose());
    poses
        .par_iter()
        .map(|(group, frame, pose, breathing)| {
            let p = posed(&asset, pose).0;
            let q = match breathing {
                Some(w) => {
                    let mut m = asset.torso.clone();
                    m.positions = corrective::apply(&asset.torso.positions, &asset.morphs, w);
                    base.check(&torso::skin(&m, &bind, &asset.skeleton.pose_world(pose)))
                }
                None => base.check(&p),
            };
            Row { group: group.clone(), frame: *frame, folds: q.folds, intersections: q.intersections, volume: region.volume(&p) / v0 - 1.0 }
        })
        .collect()
}

/// The groups every figure test checks: the clips (every frame) and the Figure poses.
fn groups(clips: &[&str]) -> Vec<String> {
    clips.iter().map(|c| c.to_string()).chain((1..=FIGURE_TARGETS.len()).map(|i| format!("figure {i}"))).collect()
}

/// The failures of `rows` in `group` (none: no new folds, no new crossings, the torso's volume within
/// ±2 % of bind), after printing what it measured.
fn group_failures(what: &str, group: &str, rows: &[Row]) -> Option<String> {
    let rs: Vec<&Row> = rows.iter().filter(|r| r.group == group).collect();
    assert!(!rs.is_empty(), "{what} {group}: nothing checked");
    let (folds, inter) = (rs.iter().map(|r| r.folds).sum::<usize>(), rs.iter().map(|r| r.intersections).sum::<usize>());
    let worst = rs.iter().map(|r| r.volume).fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
    let bad_frames: Vec<usize> = rs.iter().filter(|r| r.folds + r.intersections > 0).map(|r| r.frame).collect();
    println!(
        "  {what} {group}: {} poses, {folds} new folds, {inter} new intersecting pairs (at frames {:?}), torso volume worst {:+.2} %",
        rs.len(),
        &bad_frames[..bad_frames.len().min(8)],
        100.0 * worst
    );
    (folds > 0 || inter > 0 || worst.abs() > 0.02).then(|| format!("{what} {group}: {folds} folds, {inter} intersections, volume {:+.2} %", 100.0 * worst))
}

/// The default asset, the whole figure, over the clips and the Figure poses on every built-in rig:
/// no new folds, no new intersecting pairs (whole mesh), the torso's volume within ±2 % of bind.
#[test]
fn figure_folds_intersections_and_torso_volume_over_the_clips_and_figures() {
    let mut failures = Vec::new();
    for name in BUILTIN_RIGS {
        let t0 = std::time::Instant::now();
        let rows = figure_rows(name);
        println!("{name}: {} poses in {:.1} s", rows.len(), t0.elapsed().as_secs_f64());
        failures.extend(groups(&BUILTIN_CLIPS).iter().filter_map(|g| group_failures(name, g, &rows)));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Re-sized bodies (`Rig::with_body` at a stature, what `--stature` and the batch build) checked over
/// the roll (every second frame) and the Figure poses: the batch spans 1.45–1.95 m on adult-average.
const RESIZED: [(&str, f64); 3] = [("adult-average", 1.45), ("adult-average", 1.95), ("male-95", 1.75)];

/// Re-sized figures ([`RESIZED`]) over the roll and the Figure poses, clean as the rigs' own: a short body keeps
/// more of its girth than of its spine's length, which folded the belly in the roll's deep flexion
/// (adult-average at 1.45 m: 454 folds, 1 151 crossings, +2.70 % of the torso's volume).
#[test]
fn resized_figures_neither_fold_nor_cross_over_the_roll_and_figures() {
    let mut failures = Vec::new();
    for (name, stature) in RESIZED {
        let rig = Rig::resolve(name).unwrap().with_body(Some(stature), None, name).unwrap();
        assert!((rig.anthropometry.stature - stature).abs() < 1e-9, "{name}: re-sized to {}", rig.anthropometry.stature);
        let rows = figure_rows_of(&rig, &["roll"], 2);
        failures.extend(groups(&["roll"]).iter().filter_map(|g| group_failures(&format!("{name}@{stature}"), g, &rows)));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Slices mode on the figure: rigid slices, no morphs; building and skinning it at the Figure poses and
/// the roll's deepest frame gives finite positions (the measures above are for smooth skin).
#[test]
fn the_figure_in_slices_mode_builds_and_skins() {
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let asset = Asset::with_body(rig.clone(), &rig.rest_pose(), SkinMode::Slices, BodyKind::Figure).unwrap();
        assert!(asset.morphs.is_empty(), "{name}: slices carry no morphs");
        asset.validate("slices figure").unwrap();
        let anim = clip::bake(&rig, &Clip::builtin("roll").unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
        let deepest = (0..anim.frames()).max_by(|&a, &b| anim.targets[a].flexion.total_cmp(&anim.targets[b].flexion)).unwrap();
        let mut poses: Vec<Vec<Angles>> = vec![anim.frame(deepest).iter().map(|q| rotation_angles(q.as_dquat())).collect()];
        poses.extend(FIGURE_TARGETS.iter().map(|t| bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(*t))).unwrap().joints));
        let bind = asset.skeleton.pose_world(&rig.rest_pose());
        for pose in &poses {
            let p = torso::skin(&asset.torso, &bind, &asset.skeleton.pose_world(pose));
            assert!(p.iter().all(|v| v.is_finite()), "{name}: non-finite slices skin");
            let moved = p.iter().zip(&asset.torso.positions).map(|(a, b)| (*a - *b).length()).fold(0.0f32, f32::max);
            assert!(moved > 0.05, "{name}: the slices do not move ({moved} m)");
        }
    }
}

/// The torso cut from the figure (`--body torso`), smooth skin with its correctives and breathing shape,
/// over the three clips and the Figure 1–6 targets on every built-in rig: new folds and new intersecting
/// pairs (the breathing shape at the clip's weight) and the volume (the correctives alone: breathing adds
/// volume on purpose): none of either, the volume within ±2 % of bind.
#[test]
fn the_torso_cut_folds_intersections_and_volume_over_the_clips_and_figures() {
    let mut failures = Vec::new();
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let asset = Asset::with_body(rig.clone(), &rig.rest_pose(), SkinMode::Smooth, BodyKind::TorsoCut).unwrap();
        assert!(asset.has_breath(), "{name}: the cut torso breathes");
        let base = Baseline::new(&asset.torso.positions, &asset.torso.indices);
        let bind = asset.skeleton.pose_world(&rig.rest_pose());
        let mut plain_worst: f64 = 0.0;
        // (group, folds, intersections, worst volume change)
        let mut groups: Vec<(String, usize, usize, f64)> = Vec::new();
        for c in BUILTIN_CLIPS {
            let anim = clip::bake(&rig, &Clip::builtin(c).unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
            let mut g = (c.to_string(), 0, 0, 0.0f64);
            for k in 0..anim.frames() {
                let pose: Vec<Angles> = anim.frame(k).iter().map(|q| rotation_angles(q.as_dquat())).collect();
                let world = asset.skeleton.pose_world(&pose);
                let mut m = asset.torso.clone();
                m.positions = corrective::apply(&asset.torso.positions, &asset.morphs, &asset.animation_morph_weights(&anim, k));
                let q = base.check(&torso::skin(&m, &bind, &world));
                let (corrected, plain) = posed(&asset, &pose);
                let dv = base.check(&corrected).volume_change;
                g = (g.0, g.1 + q.folds, g.2 + q.intersections, if dv.abs() > g.3.abs() { dv } else { g.3 });
                plain_worst = plain_worst.max(base.check(&plain).volume_change.abs());
            }
            groups.push(g);
        }
        for (i, t) in FIGURE_TARGETS.iter().enumerate() {
            let pose = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(*t))).unwrap().joints;
            let q = base.check(&posed(&asset, &pose).0);
            groups.push((format!("figure {}", i + 1), q.folds, q.intersections, q.volume_change));
        }
        for (group, folds, inter, volume) in &groups {
            println!("  {name} torso cut {group}: {folds} new folds, {inter} new intersecting pairs, volume worst {:+.2} %", 100.0 * volume);
            if *folds > 0 || *inter > 0 || volume.abs() > 0.02 {
                failures.push(format!("{name} {group}: {folds} folds, {inter} intersections, volume {:+.2} %", 100.0 * volume));
            }
        }
        // Plain skinning must lose clearly more than the correctives leave (the chain's lumbar limit,
        // `bind::LUMBAR_FRONT`, brings male-95's plain loss in the clips to about 1.3 %).
        let corrected_worst = groups.iter().map(|g| g.3.abs()).fold(0.0, f64::max);
        assert!(
            plain_worst > 0.01 && plain_worst > 2.0 * corrected_worst,
            "{name}: plain skinning changes the cut torso's volume by only {:.2} % (correctives {:.2} %), so this test proves nothing",
            100.0 * plain_worst,
            100.0 * corrected_worst
        );
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
