//! The spine database files: the 25-joint cervical rig loads by path, chains C0..S1 and bends; every
//! rig's limits are rest ± a range and the thoracolumbar joints agree between rigs of the same body.

use std::path::PathBuf;

use spinerig::bend::{BendParams, SUM_TOLERANCE, bend};
use spinerig::rig::{Angles, Dof, Rig};

use crate::common::run_ok;

fn cervical_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rigs").join("cervical-25.json")
}

#[test]
fn cervical_rig_has_25_joints_chaining_c0_to_s1() {
    let rig = Rig::load(&cervical_path()).unwrap();
    assert_eq!(rig.name, "cervical-25");
    assert_eq!(rig.len(), 25);
    let names: Vec<&str> = rig.joints.iter().map(|j| j.name.as_str()).collect();
    let mut expect: Vec<String> = (0..7).map(|i| format!("C{i}_C{}", i + 1)).collect();
    expect.push("C7_T1".into());
    expect.extend((1..12).map(|i| format!("T{i}_T{}", i + 1)));
    expect.push("T12_L1".into());
    expect.extend((1..5).map(|i| format!("L{i}_L{}", i + 1)));
    expect.push("L5_S1".into());
    assert_eq!(names, expect);
    let verts: Vec<&str> = rig.vertebrae.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(verts.len(), 24);
    assert_eq!((verts[0], verts[6], verts[7], verts[23]), ("C1", "C7", "T1", "L5"));
    // No disc at the synovial C0-C1 and C1-C2 joints; discs elsewhere.
    assert_eq!(rig.joints[0].disk_height, 0.0);
    assert_eq!(rig.joints[1].disk_height, 0.0);
    assert!(rig.joints[2..].iter().all(|j| j.disk_height > 0.0));
    // C1-C2 carries most of the neck's axial rotation (White & Panjabi: 40 of 75 degrees one side).
    assert_eq!(rig.joints[1].limits.axial, [-40.0, 40.0]);
}

#[test]
fn cervical_rig_thoracolumbar_part_equals_adult_average() {
    let c = Rig::load(&cervical_path()).unwrap();
    let a = Rig::builtin("adult-average").unwrap();
    assert_eq!(c.anthropometry.sacrum_height, a.anthropometry.sacrum_height);
    for (jc, ja) in c.joints[7..].iter().zip(&a.joints) {
        assert_eq!(jc, ja);
    }
    for (vc, va) in c.vertebrae[7..].iter().zip(&a.vertebrae) {
        assert_eq!(vc, va);
    }
    // The head sits lower above the top joint by the cervical column that now lies in between.
    assert!(c.anthropometry.head_height > 0.05 && c.anthropometry.head_height < a.anthropometry.head_height);
}

#[test]
fn cervical_rig_bends_and_reaches() {
    let rig = Rig::load(&cervical_path()).unwrap();
    let target = Angles::new(10.0, 20.0, 5.0);
    let r = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), target)).unwrap();
    for d in Dof::ALL {
        assert!(r.reached.get(d), "{d:?}");
        assert!((r.sum[d] - target[d]).abs() <= SUM_TOLERANCE, "{d:?}: {}", r.sum[d]);
    }
    // With the neck's 75 degrees of one-side axial rotation the paper's 108-degree twist (Figures 4, 5)
    // is within capacity (the 18-joint male-95 rig stops at 85).
    let (_, hi) = rig.limit_sums();
    assert!(hi.axial >= 108.0, "{}", hi.axial);
    let r = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::new(18.0, 108.0, -68.0))).unwrap();
    assert!(r.reached.get(Dof::Axial) && r.reached.get(Dof::Lateral) && r.reached.get(Dof::Flexion));
}

#[test]
fn cervical_rig_through_the_cli() {
    let path = cervical_path();
    let p = path.to_str().unwrap();
    let table = run_ok(&["rig", "show", "--rig", p]);
    assert!(table.contains("cervical-25") && table.contains("C0_C1") && table.contains("L5_S1"), "{table}");
    let json = run_ok(&["bend", "--rig", p, "--target", "10,20,5", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["joints"].as_array().unwrap().len(), 25);
    for d in ["flexion", "axial", "lateral"] {
        assert_eq!(v["reached"][d], true, "{d}");
    }
    let sum: f64 = v["joints"].as_array().unwrap().iter().map(|j| j["axial"].as_f64().unwrap()).sum();
    assert!((sum - 20.0).abs() < 1e-9, "{sum}");
}

#[test]
fn every_rig_has_limits_at_rest_plus_minus_a_range() {
    let mut rigs: Vec<Rig> = ["adult-average", "male-95", "female-5"].iter().map(|n| Rig::builtin(n).unwrap()).collect();
    rigs.push(Rig::load(&cervical_path()).unwrap());
    for rig in &rigs {
        for j in &rig.joints {
            // Axial and lateral are symmetric about a zero rest; flexion brackets the rest.
            for d in [Dof::Axial, Dof::Lateral] {
                let [lo, hi] = j.limits.get(d);
                assert_eq!(j.rest[d], 0.0, "{} {}", rig.name, j.name);
                assert!((lo + hi).abs() < 1e-9 && hi > 0.0, "{} {} {d:?}", rig.name, j.name);
            }
            let [lo, hi] = j.limits.flexion;
            assert!(lo < j.rest.flexion && j.rest.flexion < hi, "{} {}", rig.name, j.name);
            // Every source text resolves and says something.
            for key in [&j.source.limits, &j.source.rest, &j.source.disk_height, &j.source.flexion_axis] {
                assert!(rig.sources[key].len() > 40, "{} {} {key}", rig.name, j.name);
            }
        }
        // No placeholder survives in the bibliography.
        for (k, s) in &rig.sources {
            assert!(!s.contains('?'), "{} source {k} has a placeholder: {s}", rig.name);
        }
    }
}

/// Every built-in rig's body: the measurements are its ANSUR II regressions at its own stature and
/// weight (to the rounding of the file), and re-sizing to that same body changes nothing.
#[test]
fn rig_measurements_are_their_regressions_at_the_rig_body() {
    for name in ["adult-average", "male-95", "female-5"] {
        let rig = Rig::builtin(name).unwrap();
        let a = &rig.anthropometry;
        for ((field, value), (f2, reg)) in a.measurements().into_iter().zip(a.model.measurements.all()) {
            assert_eq!(field, f2);
            let p = reg.predict(a.stature, a.weight_kg);
            assert!((p - value).abs() < 2e-5, "{name} {field}: file {value} vs regression {p}");
            assert!(reg.r2 > 0.0 && reg.r2 < 1.0 && reg.sd > 0.0, "{name} {field}");
        }
        let same = rig.with_body(Some(a.stature), Some(a.weight_kg), name).unwrap();
        for ((f, x), (_, y)) in a.measurements().into_iter().zip(same.anthropometry.measurements()) {
            assert!((x - y).abs() < 1e-12, "{name} {f}: {x} vs {y}");
        }
        assert!((same.anthropometry.sacrum_height - a.sacrum_height).abs() < 1e-12);
        assert!((same.anthropometry.head_height - a.head_height).abs() < 1e-12);
    }
}

/// A heavier body of the same stature is broader, deeper and larger round the chest, waist and hips;
/// across the weights the sample holds at that stature every prediction stays within the range of
/// that measurement in the sample; the spine (joints, vertebrae) is untouched.
#[test]
fn weight_grows_breadths_depths_and_girths_within_the_data() {
    for name in ["adult-average", "male-95", "female-5"] {
        let rig = Rig::builtin(name).unwrap();
        let a = &rig.anthropometry;
        let m = &a.model;
        let [lo, hi] = m.weight_range_at(a.stature);
        let steps = 12;
        let mut prev: Option<Rig> = None;
        for k in 0..=steps {
            let w = lo + (hi - lo) * k as f64 / steps as f64;
            let r = rig.with_body(None, Some(w), name).unwrap();
            assert_eq!(r.joints, rig.joints);
            assert_eq!(r.vertebrae, rig.vertebrae);
            assert!((r.anthropometry.weight_kg - w).abs() < 1e-12);
            for ((field, v), (_, reg)) in r.anthropometry.measurements().into_iter().zip(m.measurements.all()) {
                if field.ends_with("_breadth") || field.ends_with("_depth") || field.ends_with("_circumference") {
                    assert!(v >= reg.range[0] && v <= reg.range[1], "{name} {field} at {w:.1} kg: {v} outside {:?}", reg.range);
                }
            }
            if let Some(p) = &prev {
                let (pa, ra) = (&p.anthropometry, &r.anthropometry);
                for (f, before, after) in [
                    ("chest_breadth", pa.chest_breadth, ra.chest_breadth),
                    ("chest_depth", pa.chest_depth, ra.chest_depth),
                    ("chest_circumference", pa.chest_circumference, ra.chest_circumference),
                    ("waist_breadth", pa.waist_breadth, ra.waist_breadth),
                    ("waist_depth", pa.waist_depth, ra.waist_depth),
                    ("waist_circumference", pa.waist_circumference, ra.waist_circumference),
                    ("hip_breadth", pa.hip_breadth, ra.hip_breadth),
                    ("hip_depth", pa.hip_depth, ra.hip_depth),
                    ("buttock_circumference", pa.buttock_circumference, ra.buttock_circumference),
                    ("bideltoid_breadth", pa.bideltoid_breadth, ra.bideltoid_breadth),
                ] {
                    assert!(after > before, "{name} {f}: {before} -> {after} as the weight rises");
                }
            }
            prev = Some(r);
        }
    }
}

/// A weight the sample does not hold (at all, or at that stature) is refused with a
/// sentence that gives the range; a taller body without a weight gets the regression's weight.
#[test]
fn weight_outside_the_sample_is_refused_and_stature_alone_moves_the_weight() {
    let rig = Rig::builtin("male-95").unwrap();
    for w in [f64::NAN, 0.0, 20.0, 300.0] {
        let e = rig.with_body(None, Some(w), "x").unwrap_err().to_string();
        assert!(e.contains("kg") && e.contains("male"), "{e}");
    }
    // 140 kg is within the men's weights, but not at 1.5 m.
    assert!(rig.with_body(Some(1.9), Some(140.0), "x").is_err() == (140.0 > rig.anthropometry.model.weight_range_at(1.9)[1]));
    let e = rig.with_body(Some(1.5), Some(140.0), "x").unwrap_err().to_string();
    assert!(e.contains("1.500 m") && e.contains("SD"), "{e}");
    let a = &rig.anthropometry;
    let taller = rig.with_body(Some(1.95), None, "x").unwrap();
    let expect = a.weight_kg + a.model.weight_on_stature.per_stature * (1.95 - a.stature);
    assert!((taller.anthropometry.weight_kg - expect).abs() < 1e-9);
    assert!(taller.anthropometry.weight_kg > a.weight_kg);
    let k = 1.95 / a.stature;
    assert!((taller.joints[5].disk_height - k * rig.joints[5].disk_height).abs() < 1e-12);
}

#[test]
fn weight_through_the_cli() {
    let json = run_ok(&["rig", "show", "--rig", "female-5", "--weight", "75", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let base: serde_json::Value = serde_json::from_str(&run_ok(&["rig", "show", "--rig", "female-5", "--json"])).unwrap();
    assert_eq!(v["anthropometry"]["weight_kg"], 75.0);
    for f in ["waist_breadth", "waist_depth", "hip_breadth", "chest_depth"] {
        assert!(v["anthropometry"][f].as_f64().unwrap() > base["anthropometry"][f].as_f64().unwrap(), "{f}");
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("heavy.glb");
    let err = crate::common::run_err(&["pose", "--rig", "female-5", "--weight", "400", "-o", out.to_str().unwrap()]);
    assert!(err.contains("--weight") && err.contains("kg"), "{err}");
    assert!(!out.exists());
    for cmd in [vec!["pose", "--weight", "90"], vec!["bake", "breathing", "--quiet", "--weight", "55", "--stature", "1.6"]] {
        let mut args = cmd.clone();
        let o = dir.path().join(format!("{}.glb", cmd[0]));
        args.extend(["-o", o.to_str().unwrap()]);
        run_ok(&args);
        assert!(o.exists(), "{cmd:?}");
    }
}

/// The lumbar flexion axes lie below the lower vertebra's upper end plate (Pearcy & Bogduk 1988), the
/// thoracic ones in the disk: the skeleton's joint nodes sit there, checked against the column stacked
/// independently from the S1 end plate (disks and vertebral-body heights), and every vertebral body centre
/// lies between its two joints' axes.
#[test]
fn flexion_axes_below_the_end_plate_sit_inside_the_lower_body() {
    use spinerig::pose::Skeleton;
    for name in ["adult-average", "male-95", "female-5"] {
        let rig = Rig::builtin(name).unwrap();
        let n = rig.len();
        let skel = Skeleton::from_rig(&rig);
        // Heights along the straight column (offsets only, no rotation), S1 end plate = 0.
        let mut node_y = vec![0.0; skel.len()];
        for i in 1..skel.len() {
            node_y[i] = node_y[skel.parents[i].unwrap()] + skel.offsets[i].y;
        }
        let mut plate = 0.0; // upper end plate of joint i's lower vertebra
        for i in (0..n).rev() {
            let j = &rig.joints[i];
            let y = node_y[skel.node_of_joint(i)];
            let expect = plate + j.flexion_axis.height * j.disk_height;
            assert!((y - expect).abs() < 1e-12, "{name} {}: node at {y}, column says {expect}", j.name);
            if j.name == "T12_L1" || j.name.starts_with('L') {
                assert!(j.flexion_axis.height < 0.0 && y < plate, "{name} {}: axis not below the end plate", j.name);
            } else {
                assert!(y > plate && y < plate + j.disk_height, "{name} {}: axis not in the disk", j.name);
            }
            if i >= 1 {
                let v = &rig.vertebrae[i - 1];
                let (node, c) = skel.vertebra_center(&rig, i - 1);
                let cy = node_y[node] + c.y;
                assert!((cy - (plate + j.disk_height + v.size[1] / 2.0)).abs() < 1e-12, "{name} {}", v.name);
                assert!(cy > y && cy < node_y[skel.node_of_joint(i - 1)], "{name} {}", v.name);
                plate += j.disk_height + v.size[1];
            }
        }
    }
}

/// The lumbar disks follow the measured series (tallest at L4-L5, lower at L5-S1).
#[test]
fn lumbar_disks_peak_at_l4_l5() {
    for name in ["adult-average", "male-95", "female-5"] {
        let rig = Rig::builtin(name).unwrap();
        let d = |j: &str| rig.joints[rig.joint_index(j).unwrap()].disk_height;
        assert!(d("L1_L2") < d("L2_L3") && d("L2_L3") < d("L3_L4") && d("L3_L4") < d("L4_L5"), "{name}");
        assert!(d("L5_S1") < d("L4_L5"), "{name}");
    }
}
