//! Bendspine: property tests of the solver's invariants over random rigs, ranges and targets, the
//! paper's Figure 1–6 targets, and the `bend` command line.

use proptest::prelude::*;
use spinerig::bend::{BendParams, SUM_TOLERANCE, bend};
use spinerig::rig::{Angles, Dof, Rig};

use crate::common::{run_err, run_ok};

const LABELS: [&str; 26] = [
    "C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "T10", "T11", "T12", "L1", "L2", "L3", "L4", "L5",
    "S1",
];

/// Per joint and DOF: (extension below rest, flexion above rest, rest).
type JointSpec = [(f64, f64, f64); 3];

/// A valid rig of `specs.len()` joints ending at S1, geometry copied from the default rig.
fn synthetic_rig(specs: &[JointSpec]) -> Rig {
    let base = Rig::default_rig();
    let n = specs.len();
    let labels = &LABELS[LABELS.len() - 1 - n..];
    let mut rig = base.clone();
    rig.name = format!("synthetic-{n}");
    rig.joints = (0..n)
        .map(|i| {
            let mut j = base.joints[i.min(base.joints.len() - 1)].clone();
            j.name = format!("{}_{}", labels[i], labels[i + 1]);
            let lim = |(below, above, rest): (f64, f64, f64)| [rest - below, rest + above];
            j.limits.flexion = lim(specs[i][0]);
            j.limits.axial = lim(specs[i][1]);
            j.limits.lateral = lim(specs[i][2]);
            j.rest = Angles::new(specs[i][0].2, specs[i][1].2, specs[i][2].2);
            j
        })
        .collect();
    rig.vertebrae = (0..n - 1)
        .map(|v| {
            let mut x = base.vertebrae[v.min(base.vertebrae.len() - 1)].clone();
            x.name = labels[v + 1].to_string();
            x
        })
        .collect();
    rig.validate("synthetic").expect("synthetic rig is valid");
    rig
}

fn joint_spec() -> impl Strategy<Value = JointSpec> {
    let dof = (0.0..20.0f64, 0.0..20.0f64, -15.0..15.0f64);
    [dof.clone(), dof.clone(), dof]
}

/// A rig, a pose within its limits (fractions), and bend parameters.
#[derive(Debug, Clone)]
struct Case {
    rig: Rig,
    current: Vec<Angles>,
    params: BendParams,
}

fn case() -> impl Strategy<Value = Case> {
    (2usize..25)
        .prop_flat_map(|n| {
            (
                proptest::collection::vec(joint_spec(), n),
                proptest::collection::vec([0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64], n),
                0..n,
                0..n,
                any::<prop::sample::Index>(),
                proptest::option::of(any::<prop::sample::Index>()),
                prop_oneof![Just(0.0), Just(1.0), 0.0..1.0f64],
                any::<bool>(),
                [-1.3..1.3f64, -1.3..1.3f64, -1.3..1.3f64],
            )
        })
        .prop_map(|(specs, fracs, from, to, init, resistor, resistance, zero_interp, t)| {
            let rig = synthetic_rig(&specs);
            let current: Vec<Angles> = rig
                .joints
                .iter()
                .zip(&fracs)
                .map(|(j, f)| {
                    let mut a = Angles::ZERO;
                    for d in Dof::ALL {
                        let [lo, hi] = j.limits.get(d);
                        a[d] = lo + f[d as usize] * (hi - lo);
                    }
                    a
                })
                .collect();
            let (a, b) = (from.min(to), from.max(to));
            let k = a + init.index(b - a + 1);
            let resistor = resistor.map(|r| a + r.index(b - a + 1)).filter(|&r| r != k);
            // Targets span a bit beyond the reachable interval, so some are unreachable.
            let mut target = Angles::ZERO;
            for d in Dof::ALL {
                let (lo, hi) = reach(&rig, &current, a, b, d);
                target[d] = (lo + hi) / 2.0 + t[d as usize] * (hi - lo) / 2.0;
            }
            let params = BendParams { target, from, to, initiator: Some(k), resistor, resistance, zero_interp };
            Case { rig, current, params }
        })
}

/// The interval of sums reachable in DOF `d` with joints a..=b active, others frozen at `current`.
fn reach(rig: &Rig, current: &[Angles], a: usize, b: usize, d: Dof) -> (f64, f64) {
    let mut lo = 0.0;
    let mut hi = 0.0;
    for (i, (j, c)) in rig.joints.iter().zip(current).enumerate() {
        let [l, h] = j.limits.get(d);
        if i >= a && i <= b {
            lo += l;
            hi += h;
        } else {
            lo += c[d];
            hi += c[d];
        }
    }
    (lo, hi)
}

fn active(p: &BendParams, i: usize) -> bool {
    let (a, b) = p.range();
    i >= a && i <= b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    #[test]
    fn sums_hit_reachable_targets_limits_hold_frozen_stay(c in case()) {
        let r = bend(&c.rig, &c.current, &c.params).unwrap();
        let (a, b) = c.params.range();
        for d in Dof::ALL {
            let (lo, hi) = reach(&c.rig, &c.current, a, b, d);
            let t = c.params.target[d];
            let reachable = t >= lo - 1e-12 && t <= hi + 1e-12;
            prop_assert_eq!(r.reached.get(d), reachable, "{:?}: target {} in [{}, {}]", d, t, lo, hi);
            if reachable {
                prop_assert!((r.sum[d] - t).abs() <= SUM_TOLERANCE, "{:?} sum {} target {}", d, r.sum[d], t);
            } else {
                // Clamped: every active joint at the limit in the move's direction.
                for (i, j) in c.rig.joints.iter().enumerate() {
                    if active(&c.params, i) {
                        let [l, h] = j.limits.get(d);
                        prop_assert_eq!(r.joints[i][d], if t > hi { h } else { l });
                    }
                }
            }
            for (i, j) in c.rig.joints.iter().enumerate() {
                let [l, h] = j.limits.get(d);
                prop_assert!(r.joints[i][d] >= l && r.joints[i][d] <= h, "joint {} {:?} {} outside [{}, {}]", i, d, r.joints[i][d], l, h);
                if !active(&c.params, i) {
                    prop_assert_eq!(r.joints[i][d], c.current[i][d], "frozen joint {} moved", i);
                }
            }
        }
    }

    #[test]
    fn target_at_sum_of_limits_puts_every_joint_at_its_limit(c in case(), upper in any::<bool>()) {
        let (a, b) = c.params.range();
        let mut p = c.params.clone();
        for d in Dof::ALL {
            let (lo, hi) = reach(&c.rig, &c.current, a, b, d);
            p.target[d] = if upper { hi } else { lo };
        }
        let r = bend(&c.rig, &c.current, &p).unwrap();
        prop_assert!(r.reached.all());
        for (i, j) in c.rig.joints.iter().enumerate() {
            if active(&p, i) {
                for d in Dof::ALL {
                    let [l, h] = j.limits.get(d);
                    prop_assert_eq!(r.joints[i][d], if upper { h } else { l }, "joint {} {:?}", i, d);
                }
            }
        }
    }

    #[test]
    fn unbending_to_the_rest_sums_returns_every_joint_to_rest(c in case()) {
        let mut p = c.params.clone();
        p.zero_interp = true;
        for d in Dof::ALL {
            p.target[d] = (0..c.rig.len())
                .map(|i| if active(&p, i) { c.rig.joints[i].rest[d] } else { c.current[i][d] })
                .sum();
        }
        let r = bend(&c.rig, &c.current, &p).unwrap();
        prop_assert!(r.reached.all());
        for (i, j) in c.rig.joints.iter().enumerate() {
            let expect = if active(&p, i) { j.rest } else { c.current[i] };
            for d in Dof::ALL {
                prop_assert!((r.joints[i][d] - expect[d]).abs() < 1e-9, "joint {} {:?}: {} vs {}", i, d, r.joints[i][d], expect[d]);
            }
        }
    }

    #[test]
    fn zero_interpolation_across_rest_equals_bending_from_rest(c in case()) {
        let mut p = c.params.clone();
        p.zero_interp = true;
        let from_rest: Vec<Angles> = (0..c.rig.len())
            .map(|i| if active(&p, i) { c.rig.joints[i].rest } else { c.current[i] })
            .collect();
        let a = bend(&c.rig, &c.current, &p).unwrap();
        let b = bend(&c.rig, &from_rest, &p).unwrap();
        let cur = spinerig::pose::sums(&c.current);
        let rest = spinerig::pose::sums(&from_rest);
        for d in Dof::ALL {
            let t = p.target[d];
            let crosses = (rest[d] - cur[d]) * (t - rest[d]) > 0.0;
            if crosses {
                for i in 0..c.rig.len() {
                    prop_assert!((a.joints[i][d] - b.joints[i][d]).abs() < 1e-9, "joint {} {:?}", i, d);
                }
            }
        }
    }

    #[test]
    fn the_three_dofs_are_independent(c in case(), other in -1.0..1.0f64) {
        let r1 = bend(&c.rig, &c.current, &c.params).unwrap();
        for d in Dof::ALL {
            let mut p = c.params.clone();
            // Change the two other DOFs' targets; this DOF's result must not change.
            for e in Dof::ALL {
                if e != d {
                    p.target[e] += other * 10.0;
                }
            }
            let r2 = bend(&c.rig, &c.current, &p).unwrap();
            for i in 0..c.rig.len() {
                prop_assert_eq!(r1.joints[i][d], r2.joints[i][d]);
            }
        }
    }

    #[test]
    fn bending_to_the_current_sums_is_the_identity(c in case()) {
        let mut p = c.params.clone();
        p.target = spinerig::pose::sums(&c.current);
        let r = bend(&c.rig, &c.current, &p).unwrap();
        prop_assert_eq!(r.joints, c.current);
    }
}

/// The paper's Figures 1–6 targets, on the male-95 rig: each DOF either reaches its target exactly or is
/// reported unreached at the rig's capacity in that direction.
#[test]
fn paper_figures_1_to_6_reach_or_report_capacity() {
    let rig = Rig::builtin("male-95").unwrap();
    let (lo, hi) = rig.limit_sums();
    let figures = [(-52.0, 58.0, -7.0), (-1.0, -60.0, -6.0), (3.0, -42.0, 23.0), (-10.0, 108.0, -45.0), (18.0, 108.0, -68.0), (-33.0, 39.0, 6.0)];
    let mut unreached = Vec::new();
    for (fig, &(f, a, l)) in figures.iter().enumerate() {
        let target = Angles::new(f, a, l);
        let p = BendParams::new(rig.len(), target);
        let r = bend(&rig, &rig.rest_pose(), &p).unwrap();
        for d in Dof::ALL {
            let t = target[d];
            let reachable = t >= lo[d] && t <= hi[d];
            assert_eq!(r.reached.get(d), reachable, "figure {} {:?}", fig + 1, d);
            if reachable {
                assert!((r.sum[d] - t).abs() <= SUM_TOLERANCE);
            } else {
                let cap = if t > hi[d] { hi[d] } else { lo[d] };
                assert_eq!(r.capacity[d], cap);
                assert!((r.sum[d] - cap).abs() <= SUM_TOLERANCE);
                unreached.push((fig + 1, d));
            }
        }
    }
    // With the sourced limits of male-95 (capacities: flexion −61° to +98° about a rest sum of −9.8°,
    // Σ one-side axial ±85°, Σ one-side lateral ±110°) only the 108° twists of Figures 4 and 5 are beyond
    // the spine's axial capacity (the 25-joint cervical rig, ±160°, reaches them: tests/integration/rigs.rs).
    assert_eq!(unreached, vec![(4, Dof::Axial), (5, Dof::Axial)]);
}

#[test]
fn cli_bend_table_and_json_agree_and_chain() {
    let table = run_ok(&["bend", "--target", "-52,58,-7", "--rig", "male-95"]);
    assert!(table.contains("C7_T1") && table.contains("L5_S1") && table.contains("sum"));
    let json = run_ok(&["bend", "--target", "-52,58,-7", "--rig", "male-95", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["joints"].as_array().unwrap().len(), Rig::builtin("male-95").unwrap().len());
    assert_eq!(v["reached"]["axial"], true);
    let sum: f64 = v["joints"].as_array().unwrap().iter().map(|j| j["flexion"].as_f64().unwrap()).sum();
    assert!((sum + 52.0).abs() < 1e-9);
    // --current takes that JSON, so bends chain.
    let dir = tempfile::tempdir().unwrap();
    let pose = dir.path().join("pose.json");
    std::fs::write(&pose, &json).unwrap();
    let next = run_ok(&["bend", "--target", "-40,58,-7", "--rig", "male-95", "--current", pose.to_str().unwrap(), "--json"]);
    let v2: serde_json::Value = serde_json::from_str(&next).unwrap();
    assert_eq!(v2["sum"]["flexion"].as_f64().unwrap().round(), -40.0);
    // Unreachable: table says so with the capacity.
    let t = run_ok(&["bend", "--target", "0,108,0", "--rig", "male-95"]);
    assert!(t.contains("axial target 108") && t.contains("unreached") && t.contains("capacity"), "{t}");
    // from/to in either order give the same result.
    let a = run_ok(&["bend", "--target", "10,0,0", "--from", "T5_T6", "--to", "L2_L3", "--json"]);
    let b = run_ok(&["bend", "--target", "10,0,0", "--from", "14", "--to", "5", "--json"]);
    assert_eq!(a, b);
}

#[test]
fn cli_bend_rejects_bad_input_with_one_sentence() {
    let cases: &[(&[&str], &str)] = &[
        (&["bend", "--target", "1,2"], "three"),
        (&["bend", "--target", "nan,0,0"], "finite"),
        (&["bend", "--target", "1,x,0"], "not a number"),
        (&["bend", "--target", "0,0,0", "--from", "T99"], "T99"),
        (&["bend", "--target", "0,0,0", "--resistance", "1.5"], "resistance"),
        (&["bend", "--target", "0,0,0", "--from", "T1_T2", "--to", "T5_T6", "--initiator", "L1_L2"], "initiator"),
        (&["bend", "--target", "0,0,0", "--rig", "no-such-rig"], "no-such-rig"),
        (&["bend", "--target", "0,0,0", "--current", "/nonexistent/pose.json"], "pose.json"),
    ];
    for (args, needle) in cases {
        let err = run_err(args);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().filter(|l| !l.trim().is_empty() && !l.starts_with("For more") && !l.starts_with("Usage")).count(), 1, "{args:?}: {err}");
    }
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"joints\": [").unwrap();
    let err = run_err(&["bend", "--target", "0,0,0", "--current", bad.to_str().unwrap()]);
    assert!(err.contains("bad.json") && err.contains("line"), "{err}");
}

#[test]
fn rig_files_are_validated_with_file_joint_and_field() {
    let rig = Rig::default_rig();
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["joints"][3]["limits"]["flexion"] = serde_json::json!([5.0, -5.0]);
    let p = write("minmax.json", v.to_string());
    let err = run_err(&["rig", "show", "--rig", p.to_str().unwrap()]);
    assert!(err.contains("minmax.json") && err.contains("T3_T4") && err.contains("limits.flexion"), "{err}");

    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["joints"][5]["rest"]["axial"] = serde_json::json!(90.0);
    let err = run_err(&["rig", "show", "--rig", write("rest.json", v.to_string()).to_str().unwrap()]);
    assert!(err.contains("rest.axial") && err.contains("outside"), "{err}");

    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["joints"][2]["name"] = serde_json::json!("T1_T2");
    let err = run_err(&["rig", "show", "--rig", write("dup.json", v.to_string()).to_str().unwrap()]);
    assert!(err.contains("T1_T2"), "{err}");

    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["joints"][0]["stiffness"] = serde_json::json!(1);
    let err = run_err(&["rig", "show", "--rig", write("unknown.json", v.to_string()).to_str().unwrap()]);
    assert!(err.contains("stiffness"), "{err}");

    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["vertebrae"][4]["size"][1] = serde_json::json!(-0.01);
    let err = run_err(&["rig", "show", "--rig", write("neg.json", v.to_string()).to_str().unwrap()]);
    assert!(err.contains("vertebrae[4]") && err.contains("height"), "{err}");

    let mut v: serde_json::Value = serde_json::from_str(&rig.to_json()).unwrap();
    v["joints"][7].as_object_mut().unwrap().remove("disk_height");
    let err = run_err(&["rig", "show", "--rig", write("missing.json", v.to_string()).to_str().unwrap()]);
    assert!(err.contains("disk_height"), "{err}");

    // A number too large for f64 in place of joint 7's disk height.
    let text = rig.to_json();
    let joint = text.find(&format!("\"name\": \"{}\"", rig.joints[7].name)).unwrap();
    let value = joint + text[joint..].find("\"disk_height\": ").unwrap() + "\"disk_height\": ".len();
    let end = value + text[value..].find([',', '\n']).unwrap();
    let huge = format!("{}1e999{}", &text[..value], &text[end..]);
    let err = run_err(&["rig", "show", "--rig", write("huge.json", huge).to_str().unwrap()]);
    assert!(err.contains("huge.json") && err.contains("joints[7].disk_height") && err.contains("out of range"), "{err}");
}

#[test]
fn builtin_rigs_load_and_differ_in_size() {
    let show = run_ok(&["rig", "show", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&show).unwrap();
    assert_eq!(v["name"], "adult-average");
    assert!(v["joints"][0]["limits"]["flexion"].is_array());
    let names: Vec<&str> = v["joints"].as_array().unwrap().iter().map(|j| j["name"].as_str().unwrap()).collect();
    let default = Rig::default_rig();
    let want: Vec<&str> = default.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, want);
    let m = Rig::builtin("male-95").unwrap();
    let f = Rig::builtin("female-5").unwrap();
    assert!(m.anthropometry.stature > f.anthropometry.stature);
    assert!(m.vertebrae[10].size[1] > f.vertebrae[10].size[1]);
    // Every number's source resolves (validate checks it; re-check that sources are non-empty text).
    for r in [&m, &f, &Rig::default_rig()] {
        assert!(r.sources.values().all(|s| s.len() > 20));
        // A round trip through the JSON the CLI prints gives back the same rig.
        assert_eq!(&Rig::from_json(&r.to_json(), "roundtrip").unwrap(), r);
    }
    let table = run_ok(&["rig", "show", "--rig", "female-5"]);
    assert!(table.contains("female-5") && table.contains("L5_S1") && table.contains("sources"));
}
