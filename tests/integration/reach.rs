//! Reach: the target search over the three Bendspine sums, on the built-in rigs and the cervical rig.

use glam::DVec3;
use proptest::prelude::*;
use spinerig::bend::{BendParams, bend};
use spinerig::pose::Skeleton;
use spinerig::reach::{Goal, reach};
use spinerig::rig::{Angles, Dof, Rig};

use crate::common::{run_err, run_ok};

fn cervical() -> Rig {
    Rig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/cervical-25.json")).unwrap()
}

/// Where the head goes for a target given as fractions of each DOF's reach.
fn head_at(rig: &Rig, p: &BendParams, f: [f64; 3]) -> (Angles, DVec3) {
    let (lo, hi) = rig.limit_sums();
    let t = Angles::from_fn(|d| lo[d] + f[d as usize] * (hi[d] - lo[d]));
    let r = bend(rig, &rig.rest_pose(), &BendParams { target: t, ..p.clone() }).unwrap();
    let skel = Skeleton::from_rig(rig);
    (t, skel.pose_world(&r.joints)[skel.head()].translation)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A point the head reaches for some target is reached again within 1 mm, and the reported site,
    /// distance and target agree with a bend of that target.
    #[test]
    fn points_inside_the_workspace_are_reached_within_a_millimetre(r in 0usize..3, f in [0.05..0.95f64, 0.05..0.95f64, 0.05..0.95f64], site_joint in any::<bool>()) {
        let rig = vec![Rig::default_rig(), Rig::builtin("male-95").unwrap(), cervical()].swap_remove(r);
        let p = BendParams::new(rig.len(), Angles::ZERO);
        let skel = Skeleton::from_rig(&rig);
        let (t, head) = head_at(&rig, &p, f);
        let (site, point) = if site_joint {
            let b = bend(&rig, &rig.rest_pose(), &BendParams { target: t, ..p.clone() }).unwrap();
            ("3", skel.pose_world(&b.joints)[skel.node_of_joint(3)].translation)
        } else {
            ("head", head)
        };
        let out = reach(&rig, &rig.rest_pose(), &p, &Goal::point(site, point), "test").unwrap();
        prop_assert!(out.distance < 1e-3, "{} m left for {point:?} on {}", out.distance, rig.name);
        let again = bend(&rig, &rig.rest_pose(), &BendParams { target: out.target, ..p.clone() }).unwrap();
        let node = if site_joint { skel.node_of_joint(3) } else { skel.head() };
        let at = skel.pose_world(&again.joints)[node].translation;
        prop_assert!((at - out.site).length() < 1e-12);
        prop_assert!(((at - point).length() - out.distance).abs() < 1e-12);
    }
}

#[test]
fn a_point_out_of_reach_gets_the_closest_pose_and_the_distance() {
    let rig = Rig::default_rig();
    let p = BendParams::new(rig.len(), Angles::ZERO);
    let point = DVec3::new(0.0, 3.0, 0.0);
    let out = reach(&rig, &rig.rest_pose(), &p, &Goal::point("head", point), "test").unwrap();
    // Straight up, beyond the stature: no target comes closer than the search's, on a fine grid.
    let mut best = f64::INFINITY;
    for i in 0..=10 {
        for j in 0..=10 {
            for k in 0..=10 {
                let (_, h) = head_at(&rig, &p, [i as f64 / 10.0, j as f64 / 10.0, k as f64 / 10.0]);
                best = best.min((h - point).length());
            }
        }
    }
    assert!(out.distance > 1.0, "{}", out.distance);
    assert!(out.distance <= best + 1e-6, "search {} vs grid {best}", out.distance);
    assert!((out.site - point).length() - out.distance < 1e-12);
    for d in Dof::ALL {
        assert!(out.bend.reached[d]);
    }
}

#[test]
fn cli_reach_prints_the_target_and_distance_and_names_bad_input() {
    let rig = Rig::default_rig();
    let (_, point) = head_at(&rig, &BendParams::new(rig.len(), Angles::ZERO), [0.7, 0.4, 0.3]);
    let to = format!("{},{},{}", point.x, point.y, point.z);
    let j: serde_json::Value = serde_json::from_str(&run_ok(&["reach", "--site", "head", "--to", &to, "--json"])).unwrap();
    assert_eq!(j["target"].as_array().unwrap().len(), 3);
    let d = j["distance"].as_f64().unwrap();
    let s: Vec<f64> = j["site"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let gap = ((s[0] - point.x).powi(2) + (s[1] - point.y).powi(2) + (s[2] - point.z).powi(2)).sqrt();
    assert!((gap - d).abs() < 1e-9 && d < 1e-3, "distance {d}, gap {gap}");
    let t: Vec<String> = j["target"].as_array().unwrap().iter().map(|v| v.to_string()).collect();
    let b: serde_json::Value = serde_json::from_str(&run_ok(&["bend", "--target", &t.join(","), "--json"])).unwrap();
    assert_eq!(b["joints"], j["joints"], "the reported target bends to the reported pose");
    assert!(run_err(&["reach", "--site", "X9_Y9", "--to", "0,1,0"]).contains("site"));
    assert!(run_err(&["reach", "--to", "0,1"]).contains("X,Y,Z"));
    assert!(run_err(&["reach", "--to", "0,1.5,0", "--through", "Q"]).contains("--through"));
}

#[test]
fn a_clip_move_reaches_its_point_at_its_key() {
    use spinerig::clip::{Clip, Length, run};
    let rig = Rig::default_rig();
    let (_, point) = head_at(&rig, &BendParams::new(rig.len(), Angles::ZERO), [0.65, 0.3, 0.55]);
    let json = format!(r#"{{"keys":[{{"time":1,"moves":[{{"reach":{{"site":"head","to":[{},{},{}]}}}}]}}]}}"#, point.x, point.y, point.z);
    let clip = Clip::from_json(&json, "reach.json", "reach").unwrap();
    let plan = clip.plan(&rig, "reach.json").unwrap();
    let skel = Skeleton::from_rig(&rig);
    let mut last = DVec3::ZERO;
    run(&rig, &plan, 10, Length::Cycles(1), |f| {
        last = skel.pose_world(f.pose)[skel.head()].translation;
        Ok(())
    })
    .unwrap();
    assert!((last - point).length() < 1e-3, "head ends {} m from the point", (last - point).length());
    let far = r#"{"keys":[{"time":1,"moves":[{"reach":{"site":"head","to":[0,3,0]}}]}]}"#;
    let e = Clip::from_json(far, "far.json", "far").unwrap().plan(&rig, "far.json").unwrap_err().to_string();
    assert!(e.contains("keys[0].moves[0].reach.to") && e.contains("out of reach") && e.contains("mm"), "{e}");
    let both = r#"{"keys":[{"time":1,"moves":[{"reach":{"site":"head","to":[0,1,0]},"offset":{"flexion":1}}]}]}"#;
    assert!(Clip::from_json(both, "b.json", "b").unwrap_err().to_string().contains("keys[0].moves[0].reach"));
}

/// Where the head is and which way it faces (its frame's +Z) for a target given as fractions of reach.
fn head_pose_at(rig: &Rig, p: &BendParams, f: [f64; 3]) -> (DVec3, DVec3) {
    let (t, _) = head_at(rig, p, f);
    let r = bend(rig, &rig.rest_pose(), &BendParams { target: t, ..p.clone() }).unwrap();
    let skel = Skeleton::from_rig(rig);
    let w = skel.pose_world(&r.joints)[skel.head()];
    (w.translation, w.matrix3 * spinerig::reach::FACING)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// A position and facing the head takes together for some target are met again within 1 mm and
    /// 0.1°: the search stops at a residual of 0.1 mm, where a degree weighs ORIENT_WEIGHT·π/180 =
    /// 1.75 mm, so what it leaves is at most 0.1 mm and 0.06°; the bounds allow for the grid's seeds
    /// finding that basin, as the position-only test does.
    #[test]
    fn a_reachable_orientation_is_met_with_its_point(r in 0usize..2, f in [0.1..0.9f64, 0.1..0.9f64, 0.1..0.9f64]) {
        let rig = vec![Rig::default_rig(), cervical()].swap_remove(r);
        let p = BendParams::new(rig.len(), Angles::ZERO);
        let (point, facing) = head_pose_at(&rig, &p, f);
        let out = reach(&rig, &rig.rest_pose(), &p, &Goal::point("head", point).facing(Some(facing * 3.0)), "test").unwrap();
        let angle = out.angle.unwrap();
        prop_assert!(out.distance < 1e-3 && angle < 0.1, "{} m and {angle}° left on {}", out.distance, rig.name);
        prop_assert!((out.facing.dot(facing.normalize()).clamp(-1.0, 1.0).acos().to_degrees() - angle).abs() < 1e-5);
    }
}

#[test]
fn an_unreachable_orientation_reports_the_angle_left() {
    let rig = Rig::default_rig();
    let p = BendParams::new(rig.len(), Angles::ZERO);
    let (point, _) = head_pose_at(&rig, &p, [0.6, 0.5, 0.5]);
    // Facing straight back while the head stays in front of the body: no target turns it so.
    let back = DVec3::new(0.0, 0.0, -1.0);
    let out = reach(&rig, &rig.rest_pose(), &p, &Goal::point("head", point).facing(Some(back)), "test").unwrap();
    let angle = out.angle.unwrap();
    assert!(angle > 60.0, "{angle}°");
    // The reported angle is that of the reported pose, and the compromise is no worse than the
    // position-only answer in the combined measure the search uses.
    let skel = Skeleton::from_rig(&rig);
    let again = bend(&rig, &rig.rest_pose(), &BendParams { target: out.target, ..p.clone() }).unwrap();
    let facing = skel.pose_world(&again.joints)[skel.head()].matrix3 * spinerig::reach::FACING;
    assert!((facing.normalize().dot(back).acos().to_degrees() - angle).abs() < 1e-9);
    let plain = reach(&rig, &rig.rest_pose(), &p, &Goal::point("head", point), "test").unwrap();
    let plain_angle = plain.facing.dot(back).acos();
    let cost = |d: f64, a: f64| d * d + (spinerig::reach::ORIENT_WEIGHT * 2.0 * (a / 2.0).sin()).powi(2);
    assert!(cost(out.distance, angle.to_radians()) <= cost(plain.distance, plain_angle) + 1e-9);
    assert!(plain.angle.is_none());
    // Through the CLI: the JSON carries the angle and the unit direction asked; a zero direction is named.
    let to = format!("{},{},{}", point.x, point.y, point.z);
    let j: serde_json::Value = serde_json::from_str(&run_ok(&["reach", "--to", &to, "--orient", "0,0,-2", "--json"])).unwrap();
    assert!((j["angle"].as_f64().unwrap() - angle).abs() < 1e-6, "{j}");
    assert_eq!(j["orient"], serde_json::json!([0.0, 0.0, -1.0]));
    assert!(run_err(&["reach", "--to", &to, "--orient", "0,0,0"]).contains("--orient"));
}

#[test]
fn a_clip_reach_move_can_face_a_direction_too() {
    use spinerig::clip::{Clip, Length, run};
    let rig = Rig::default_rig();
    let p = BendParams::new(rig.len(), Angles::ZERO);
    let (point, facing) = head_pose_at(&rig, &p, [0.7, 0.35, 0.6]);
    let move_json = |o: DVec3| {
        format!(
            r#"{{"keys":[{{"time":1,"moves":[{{"reach":{{"site":"head","to":[{},{},{}],"orient":[{},{},{}]}}}}]}}]}}"#,
            point.x, point.y, point.z, o.x, o.y, o.z
        )
    };
    let plan = Clip::from_json(&move_json(facing), "r.json", "r").unwrap().plan(&rig, "r.json").unwrap();
    let skel = Skeleton::from_rig(&rig);
    let mut last = skel.pose_world(&rig.rest_pose())[skel.head()];
    run(&rig, &plan, 10, Length::Cycles(1), |f| {
        last = skel.pose_world(f.pose)[skel.head()];
        Ok(())
    })
    .unwrap();
    let angle = (last.matrix3 * spinerig::reach::FACING).normalize().dot(facing.normalize()).clamp(-1.0, 1.0).acos().to_degrees();
    assert!((last.translation - point).length() < 1e-3 && angle < 0.1, "{} m, {angle}°", (last.translation - point).length());
    let e = Clip::from_json(&move_json(DVec3::new(0.0, 0.0, -1.0)), "r.json", "r").unwrap().plan(&rig, "r.json").unwrap_err().to_string();
    assert!(e.contains("keys[0].moves[0].reach.orient") && e.contains("°"), "{e}");
    let zero = Clip::from_json(&move_json(DVec3::ZERO), "r.json", "r").unwrap_err().to_string();
    assert!(zero.contains("reach.orient") && zero.contains("not a direction"), "{zero}");
}
