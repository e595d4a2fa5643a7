//! Mesh quality of the smooth torso with its corrective shapes over the built-in clips (every frame at
//! 30 fps) and the paper's Figure 1–6 targets, on every built-in rig: no new folds (adjacent triangles
//! turning by more than 120°), no new self-intersecting triangle pairs, volume within ±2 % of bind.

use glam::Vec3;
use spinerig::asset::Asset;
use spinerig::clip::{self, BUILTIN_CLIPS, Clip, Length};
use spinerig::corrective::{self, FIGURE_TARGETS};
use spinerig::meshcheck::{Baseline, Quality};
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
        for c in BUILTIN_CLIPS {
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
