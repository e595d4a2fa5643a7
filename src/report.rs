//! Human-readable tables for the terminal (the CLI's default output; `--json` prints data instead).

use std::fmt::Write;

use crate::bend::BendResult;
use crate::body::Figure;
use crate::rig::{Dof, Rig};

/// The spine database as a table: one row per joint with limits and rest, then the vertebrae.
pub fn rig_table(rig: &Rig) -> String {
    let mut s = String::new();
    let a = &rig.anthropometry;
    let _ = writeln!(s, "rig {}: {}", rig.name, rig.description);
    let _ = writeln!(
        s,
        "stature {:.3} m, sacrum at {:.3} m, {} joints, {} vertebrae (angles in degrees, lengths in mm)\n",
        a.stature,
        a.sacrum_height,
        rig.joints.len(),
        rig.vertebrae.len()
    );
    joint_rows(&mut s, rig);
    sum_rows(&mut s, rig);
    body_rows(&mut s, rig);
    let _ = writeln!(s, "{:<6} {:>8} {:>8} {:>8}  source", "vert.", "width", "height", "depth");
    for v in &rig.vertebrae {
        let _ = writeln!(s, "{:<6} {:>8.1} {:>8.1} {:>8.1}  {}", v.name, v.size[0] * 1000.0, v.size[1] * 1000.0, v.size[2] * 1000.0, v.source);
    }
    let _ = writeln!(s, "\nsources:");
    for (k, v) in &rig.sources {
        let _ = writeln!(s, "  {k}: {v}");
    }
    s
}

/// One row per joint: limits and rest per DOF, disk height and flexion-axis placement.
fn joint_rows(s: &mut String, rig: &Rig) {
    let _ = writeln!(
        s,
        "{:>3} {:<8} {:>16} {:>6} {:>16} {:>6} {:>16} {:>6} {:>6} {:>10}",
        "#", "joint", "flexion [min,max]", "rest", "axial [min,max]", "rest", "lateral [min,max]", "rest", "disk", "axis h/d"
    );
    for (i, j) in rig.joints.iter().enumerate() {
        let lim = |d: Dof| {
            let [lo, hi] = j.limits.get(d);
            format!("[{lo:7.2},{hi:7.2}]")
        };
        let _ = writeln!(
            s,
            "{:>3} {:<8} {:>16} {:>6.2} {:>16} {:>6.2} {:>16} {:>6.2} {:>6.1} {:>4.2}/{:<4.2}",
            i,
            j.name,
            lim(Dof::Flexion),
            j.rest.flexion,
            lim(Dof::Axial),
            j.rest.axial,
            lim(Dof::Lateral),
            j.rest.lateral,
            j.disk_height * 1000.0,
            j.flexion_axis.height,
            j.flexion_axis.depth
        );
    }
}

/// The sums of the limits and rest angles, rounded in the table's columns and then exactly.
fn sum_rows(s: &mut String, rig: &Rig) {
    let rest = rig.rest_sums();
    let (lo, hi) = rig.limit_sums();
    let _ = writeln!(
        s,
        "    {:<8} [{:7.2},{:7.2}] {:>6.2} [{:7.2},{:7.2}] {:>6.2} [{:7.2},{:7.2}] {:>6.2}\n",
        "sum", lo.flexion, hi.flexion, rest.flexion, lo.axial, hi.axial, rest.axial, lo.lateral, hi.lateral, rest.lateral
    );
    let _ = writeln!(
        s,
        "sums without rounding: flexion [{}, {}] rest {}; axial [{}, {}] rest {}; lateral [{}, {}] rest {}\n",
        exact(lo.flexion),
        exact(hi.flexion),
        exact(rest.flexion),
        exact(lo.axial),
        exact(hi.axial),
        exact(rest.axial),
        exact(lo.lateral),
        exact(hi.lateral),
        exact(rest.lateral)
    );
}

/// The body: the ANSUR II sample, and each measurement with its regression's column, R² and SD.
fn body_rows(s: &mut String, rig: &Rig) {
    let a = &rig.anthropometry;
    let m = &a.model;
    let _ = writeln!(
        s,
        "body ({} ANSUR II sample, {} subjects; source {}): stature {} mm, weight {} kg (weights accepted at this stature {:.1}..{:.1} kg)",
        m.sample,
        m.count,
        a.source,
        exact(a.stature * 1000.0),
        exact(a.weight_kg),
        m.weight_range_at(a.stature)[0],
        m.weight_range_at(a.stature)[1]
    );
    let _ = writeln!(s, "{:<24} {:>10}  {:<22} {:>6} {:>7}", "measurement", "mm", "ANSUR II column", "R²", "SD mm");
    for ((field, v), (_, reg)) in a.measurements().into_iter().zip(m.measurements.all()) {
        let _ = writeln!(s, "{:<24} {:>10}  {:<22} {:>6.3} {:>7.1}", field, exact(v * 1000.0), reg.column, reg.r2, reg.sd * 1000.0);
    }
    for (field, v) in [("sacrum_height", a.sacrum_height), ("head_height", a.head_height), ("back_depth", a.back_depth)] {
        let _ = writeln!(s, "{:<24} {:>10}  (derived, see source)", field, exact(v * 1000.0));
    }
    let _ = writeln!(s);
}

/// A number without rounding beyond 1e-9 (float noise of sums), trailing zeros dropped: `-61.005`.
fn exact(x: f64) -> String {
    let t = format!("{x:.9}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".into() } else { t.into() }
}

/// A bend result as a per-joint table with sums and, for each unreached DOF, a line saying by how much.
pub fn bend_table(rig: &Rig, r: &BendResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{:>3} {:<8} {:>10} {:>10} {:>10}", "#", "joint", "flexion", "axial", "lateral");
    for (i, (j, a)) in rig.joints.iter().zip(&r.joints).enumerate() {
        let _ = writeln!(s, "{:>3} {:<8} {:>10.4} {:>10.4} {:>10.4}", i, j.name, a.flexion, a.axial, a.lateral);
    }
    let _ = writeln!(s, "    {:<8} {:>10.4} {:>10.4} {:>10.4}", "sum", r.sum.flexion, r.sum.axial, r.sum.lateral);
    let _ = writeln!(s, "    {:<8} {:>10.4} {:>10.4} {:>10.4}", "target", r.target.flexion, r.target.axial, r.target.lateral);
    for d in Dof::ALL {
        if !r.reached.get(d) {
            let _ = writeln!(
                s,
                "{} target {:.4}° is unreached: the rig's capacity in that direction is {:.4}° (short by {:.4}°); every active joint is at its limit",
                d.name(),
                r.target[d],
                r.capacity[d],
                (r.target[d] - r.sum[d]).abs()
            );
        }
    }
    s
}

/// The body's measurements beside its targets: one row per measurement, millimetres and percent.
pub fn body_table(rig: &Rig, fig: &Figure) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "body of rig {} (lengths in mm)", rig.name);
    let _ = writeln!(s, "{:<22} {:>9} {:>9} {:>8}", "measurement", "mesh", "target", "error");
    for ((name, v), (_, t)) in fig.measured.rows().into_iter().zip(fig.targets.rows()) {
        let _ = writeln!(s, "{:<22} {:>9.1} {:>9.1} {:>7.2}%", name, v * 1000.0, t * 1000.0, (v / t - 1.0) * 100.0);
    }
    s
}

/// The body's measurements as JSON: `{"rig", "measurements": [{"name", "value", "target", "error"}]}`,
/// metres, error = value / target − 1.
pub fn body_json(rig: &Rig, fig: &Figure) -> String {
    let rows: Vec<serde_json::Value> = fig
        .measured
        .rows()
        .into_iter()
        .zip(fig.targets.rows())
        .map(|((name, v), (_, t))| serde_json::json!({ "name": name, "value": v, "target": t, "error": v / t - 1.0 }))
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({ "rig": rig.name, "measurements": rows })).expect("finite numbers serialize")
}
