//! Reach: the target search over the three Bendspine sums, on the built-in rigs and the cervical rig.

use glam::DVec3;
use proptest::prelude::*;
use spinerig::bend::{BendParams, bend};
use spinerig::pose::Skeleton;
use spinerig::reach::reach;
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
        let out = reach(&rig, &rig.rest_pose(), &p, site, point, "test").unwrap();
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
    let out = reach(&rig, &rig.rest_pose(), &p, "head", point, "test").unwrap();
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
