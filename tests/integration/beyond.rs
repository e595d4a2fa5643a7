//! Beyond the paper: coupled lateral/axial motion and posture-dependent limits (off by default, the
//! paper's results unchanged), on the built-in rigs and the cervical rig.

use proptest::prelude::*;
use spinerig::bend::{BendParams, Extensions, SUM_TOLERANCE, bend};
use spinerig::rig::{Angles, Dof, Rig};

use crate::common::{run_err, run_ok};

fn cervical() -> Rig {
    Rig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/cervical-25.json")).unwrap()
}

fn rigs() -> Vec<Rig> {
    vec![Rig::default_rig(), Rig::builtin("female-5").unwrap(), cervical()]
}

/// The same rig without any coupling or posture-dependent limits.
fn stripped(rig: &Rig) -> Rig {
    let mut r = rig.clone();
    for j in &mut r.joints {
        j.coupling = None;
        j.posture_limits = None;
    }
    r
}

/// A random case: rig index, a pose as fractions of each joint's range, a range, a target as fractions
/// of the range's reach, resistance.
#[derive(Debug, Clone)]
struct Case {
    rig: Rig,
    current: Vec<Angles>,
    params: BendParams,
}

fn case() -> impl Strategy<Value = Case> {
    (0usize..3, prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64), 25), any::<prop::sample::Index>(), any::<prop::sample::Index>())
        .prop_flat_map(|(r, fr, ia, ib)| {
            let rig = rigs().swap_remove(r);
            let n = rig.len();
            let (a, b) = (ia.index(n), ib.index(n));
            let current: Vec<Angles> = rig
                .joints
                .iter()
                .zip(&fr)
                .map(|(j, f)| {
                    let at = |l: [f64; 2], t: f64| l[0] + t * (l[1] - l[0]);
                    Angles::new(at(j.limits.flexion, f.0), at(j.limits.axial, f.1), at(j.limits.lateral, f.2))
                })
                .collect();
            (Just(rig), Just(current), Just(a), Just(b), (-1.2..1.2f64, -1.2..1.2f64, -1.2..1.2f64), any::<bool>(), 0.0..1.0f64)
        })
        .prop_map(|(rig, current, a, b, t, zero_interp, resistance)| {
            let (lo, hi) = rig.limit_sums();
            let mid = |d: Dof, x: f64| (lo[d] + hi[d]) / 2.0 + x * (hi[d] - lo[d]) / 2.0;
            let target = Angles::new(mid(Dof::Flexion, t.0), mid(Dof::Axial, t.1), mid(Dof::Lateral, t.2));
            let (lo_i, hi_i) = (a.min(b), a.max(b));
            let resistor = (hi_i > lo_i + 1).then_some(hi_i);
            let params = BendParams {
                from: a,
                to: b,
                initiator: Some(lo_i),
                resistor,
                resistance: if resistor.is_some() { resistance } else { 0.0 },
                zero_interp,
                ..BendParams::new(rig.len(), target)
            };
            Case { rig, current, params }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Off, the rig's coupling and posture rules change nothing: the result is bit for bit the one of
    /// the same rig without them.
    #[test]
    fn off_is_the_paper_model_bit_for_bit(c in case()) {
        let with = bend(&c.rig, &c.current, &c.params).unwrap();
        let without = bend(&stripped(&c.rig), &c.current, &c.params).unwrap();
        prop_assert_eq!(with, without);
    }

    /// On, with the axial sum free: every active joint's axial rotation (from rest) is its coupling
    /// ratio times its lateral bending (from rest) wherever no axial limit clamps it; the lateral
    /// bend is the paper's.
    #[test]
    fn coupling_ratio_holds_per_joint_where_no_limit_clamps(c in case()) {
        let rest = c.rig.rest_pose();
        let mut p = c.params.clone();
        p.target.flexion = c.rig.rest_sums().flexion;
        p.ext = Extensions { coupling: true, free_axial: true, ..Extensions::default() };
        let r = bend(&c.rig, &rest, &p).unwrap();
        let plain = bend(&c.rig, &rest, &BendParams { ext: Extensions::default(), ..p.clone() }).unwrap();
        let (a, b) = p.range();
        prop_assert!(r.reached.axial);
        prop_assert!((r.sum.axial - r.target.axial).abs() <= SUM_TOLERANCE);
        for (i, j) in c.rig.joints.iter().enumerate() {
            prop_assert_eq!(r.joints[i].lateral, plain.joints[i].lateral, "lateral of joint {} differs from the paper's", i);
            let want = j.rest.axial + j.axial_per_lateral() * (r.joints[i].lateral - j.rest.lateral);
            let [lo, hi] = j.limits.axial;
            if i < a || i > b {
                prop_assert_eq!(r.joints[i].axial, rest[i].axial);
            } else if want > lo && want < hi {
                prop_assert!((r.joints[i].axial - want).abs() < 1e-9, "joint {} axial {} want {}", j.name, r.joints[i].axial, want);
            } else {
                prop_assert_eq!(r.joints[i].axial, want.clamp(lo, hi), "joint {} clamps onto its limit", j.name);
            }
        }
    }

    /// On, with an axial target as well: lateral is the paper's bend, the axial sum meets its target
    /// exactly whenever the reported result says it was reached, and every joint stays in its limits;
    /// frozen joints never move.
    #[test]
    fn coupled_bend_meets_both_sums_and_keeps_limits(c in case(), limits in any::<bool>()) {
        let mut p = c.params.clone();
        p.ext = Extensions { coupling: true, coupled_limits: limits, free_axial: false };
        let r = bend(&c.rig, &c.current, &p).unwrap();
        let (a, b) = p.range();
        for d in Dof::ALL {
            prop_assert_eq!(r.reached[d], (r.sum[d] - p.target[d]).abs() <= SUM_TOLERANCE, "{} reached flag is not honest", d.name());
        }
        for (i, j) in c.rig.joints.iter().enumerate() {
            if i < a || i > b {
                prop_assert_eq!(r.joints[i], c.current[i], "frozen joint {} moved", i);
                continue;
            }
            let [lo, hi] = if limits { j.axial_limits_at(r.joints[i].flexion) } else { j.limits.axial };
            prop_assert!(r.joints[i].axial >= lo - 1e-9 && r.joints[i].axial <= hi + 1e-9, "joint {} axial {} outside [{lo}, {hi}]", j.name, r.joints[i].axial);
            for d in [Dof::Flexion, Dof::Lateral] {
                let [lo, hi] = j.limits[d];
                prop_assert!(r.joints[i][d] >= lo && r.joints[i][d] <= hi);
            }
        }
    }

    /// Posture-dependent limits: every active joint ends inside its axial range at its new flexion, the
    /// reached flags are honest, and a pose already inside those ranges bent to its own sums stays put.
    #[test]
    fn posture_dependent_limits_hold_and_unreached_is_reported(c in case()) {
        let mut p = c.params.clone();
        p.ext = Extensions { coupled_limits: true, ..Extensions::default() };
        let r = bend(&c.rig, &c.current, &p).unwrap();
        let (a, b) = p.range();
        for (i, j) in c.rig.joints.iter().enumerate().filter(|(i, _)| *i >= a && *i <= b) {
            let [lo, hi] = j.axial_limits_at(r.joints[i].flexion);
            prop_assert!(r.joints[i].axial >= lo - 1e-9 && r.joints[i].axial <= hi + 1e-9, "joint {} axial {} outside [{lo}, {hi}]", j.name, r.joints[i].axial);
        }
        for d in Dof::ALL {
            prop_assert_eq!(r.reached[d], (r.sum[d] - p.target[d]).abs() <= SUM_TOLERANCE);
        }
        // The result lies inside its posture-dependent ranges: bending it to its own sums returns it.
        let again = BendParams { target: r.sum, ..p.clone() };
        let r2 = bend(&c.rig, &r.joints, &again).unwrap();
        for (x, y) in r2.joints.iter().zip(&r.joints) {
            for d in Dof::ALL {
                prop_assert!((x[d] - y[d]).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn built_in_rigs_carry_sourced_coupling_and_posture_rules() {
    for rig in rigs() {
        for j in &rig.joints {
            let c = j.coupling.as_ref().unwrap_or_else(|| panic!("{} {} has no coupling", rig.name, j.name));
            assert!(rig.sources.contains_key(&c.source));
            if let Some(p) = &j.posture_limits {
                assert!(rig.sources.contains_key(&p.source));
            }
        }
        // Lumbar coupling is contralateral above L5-S1 (positive in the rig's axes), ipsilateral at it.
        let k = |name: &str| rig.joints.iter().find(|j| j.name == name).unwrap().axial_per_lateral();
        assert!(k("T12_L1") > 0.4 && k("L4_L5") > 0.0 && k("L5_S1") < 0.0);
    }
    let c = cervical();
    let k = |name: &str| c.joints.iter().find(|j| j.name == name).unwrap().axial_per_lateral();
    assert!(k("C2_C3") < k("C6_C7") && k("C6_C7") < 0.0, "lower cervical coupling is ipsilateral, strongest at the top");
}

#[test]
fn old_rig_files_without_the_new_fields_still_load() {
    let rig = stripped(&Rig::default_rig());
    let text = rig.to_json();
    assert!(!text.contains("\"coupling\"") && !text.contains("\"posture_limits\""));
    assert_eq!(Rig::from_json(&text, "old.json").unwrap(), rig);
}

#[test]
fn bad_coupling_values_are_named() {
    let mut rig = Rig::default_rig();
    rig.joints[3].coupling.as_mut().unwrap().axial_per_lateral = f64::NAN;
    rig.joints[4].posture_limits.as_mut().unwrap().axial_shrink_at_flexion_limit = 1.5;
    rig.joints[5].coupling.as_mut().unwrap().source = "NOPE".into();
    let e = rig.validate("r.json").unwrap_err().to_string();
    for want in ["joints[3] (T3_T4).coupling.axial_per_lateral", "joints[4] (T4_T5).posture_limits.axial_shrink_at_flexion_limit", "coupling.source"] {
        assert!(e.contains(want), "{e} lacks {want}");
    }
}

#[test]
fn cli_coupling_off_prints_what_no_flag_prints_and_on_twists_the_lumbar_spine() {
    let plain = run_ok(&["bend", "--target", "0,0,20", "--json"]);
    assert_eq!(run_ok(&["bend", "--target", "0,0,20", "--json", "--coupling", "off", "--coupled-limits", "off"]), plain);
    let on: serde_json::Value = serde_json::from_str(&run_ok(&["bend", "--target", "0,free,20", "--coupling", "on", "--json"])).unwrap();
    let rig = Rig::default_rig();
    let joints = on["joints"].as_array().unwrap();
    for (j, v) in rig.joints.iter().zip(joints) {
        let (lat, ax) = (v["lateral"].as_f64().unwrap(), v["axial"].as_f64().unwrap());
        let [lo, hi] = j.limits.axial;
        let want = (j.axial_per_lateral() * lat).clamp(lo, hi);
        assert!((ax - want).abs() < 1e-9, "{}: axial {ax}, want {want}", j.name);
    }
    assert!(on["reached"]["axial"].as_bool().unwrap());
    // A given axial target is met exactly, coupling or not.
    let both: serde_json::Value = serde_json::from_str(&run_ok(&["bend", "--target", "0,10,20", "--coupling", "on", "--json"])).unwrap();
    assert!((both["sum"]["axial"].as_f64().unwrap() - 10.0).abs() < 1e-9);
    assert!((both["sum"]["lateral"].as_f64().unwrap() - 20.0).abs() < 1e-9);
    let e = run_err(&["bend", "--target", "0,free,20"]);
    assert!(e.contains("--coupling"), "{e}");
}

#[test]
fn clip_moves_take_coupling_and_an_omitted_axial_goal_follows_it() {
    use spinerig::clip::{Clip, Length, bake};
    use spinerig::pose::rotation_angles;
    let rig = Rig::default_rig();
    let clip = Clip::from_json(r#"{"keys":[{"time":1,"moves":[{"coupling":"on","offset":{"lateral":20}}]}]}"#, "c.json", "c").unwrap();
    let a = bake(&rig, &clip, 10, Length::Cycles(1), &mut |_, _| {}).unwrap();
    let last: Vec<Angles> = a.frame(a.frames() - 1).iter().map(|q| rotation_angles(q.as_dquat())).collect();
    let t12 = rig.joints.iter().position(|j| j.name == "T12_L1").unwrap();
    let ratio = last[t12].axial / last[t12].lateral;
    assert!((ratio - rig.joints[t12].axial_per_lateral()).abs() < 1e-4, "ratio {ratio}");
    let s = spinerig::rig::sums(&last);
    assert!((s.axial - a.targets[a.frames() - 1].axial).abs() < 0.01, "recorded targets are the sums");
    assert!(s.axial.abs() > 1.0, "the coupled twist is there");
}

#[test]
fn neck_clips_nod_and_turn_on_the_cervical_rig_and_built_in_clips_play_on_it() {
    use spinerig::clip::{BUILTIN_CLIPS, Clip, Length, bake, run};
    use spinerig::pose::Skeleton;
    let rig = cervical();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/clips");
    let skel = Skeleton::from_rig(&rig);
    let rest_head = skel.pose_world(&rig.rest_pose())[skel.head()].translation;
    let nod = Clip::load(&root.join("nod.json")).unwrap().plan(&rig, "nod.json").unwrap();
    let (mut forward, mut back) = (0.0f64, 0.0f64);
    run(&rig, &nod, 30, Length::Cycles(1), |f| {
        let dz = skel.pose_world(f.pose)[skel.head()].translation.z - rest_head.z;
        forward = forward.max(dz);
        back = back.min(dz);
        Ok(())
    })
    .unwrap();
    assert!(forward > 0.03 && back < -0.02, "the nod moves the head {forward} m forward and {back} m back");
    let turn = Clip::load(&root.join("head-turn.json")).unwrap().plan(&rig, "head-turn.json").unwrap();
    let c1 = rig.joints.iter().position(|j| j.name == "C1_C2").unwrap();
    run(&rig, &turn, 10, Length::Cycles(1), |f| {
        if (f.time - 1.2).abs() < 1e-9 {
            let neck: f64 = f.pose[..8].iter().map(|a| a.axial).sum();
            assert!((neck - 60.0).abs() < 1e-6, "neck axial {neck}");
            assert!(f.pose.iter().all(|a| a.axial <= f.pose[c1].axial), "C1_C2 turns most");
        }
        Ok(())
    })
    .unwrap();
    for name in BUILTIN_CLIPS {
        bake(&rig, &Clip::builtin(name).unwrap(), 15, Length::Cycles(1), &mut |_, _| {}).unwrap();
    }
}
