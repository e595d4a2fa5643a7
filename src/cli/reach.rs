//! `spinerig reach --site head|J --to X,Y,Z`: the Bendspine target that brings a site closest to a point.

use anyhow::Result;
use clap::Args;
use glam::DVec3;
use spinerig::bend::ExtensionSpec;
use spinerig::error::{FieldPath, Source};
use spinerig::pose::name_angles;
use spinerig::reach::Goal;
use spinerig::{Angles, BendSpec};

use super::common::RigArg;

/// Arguments of `spinerig reach`.
#[derive(Args, Debug)]
pub struct ReachCli {
    /// The site to bring to the point: `head` or a joint name or index.
    #[arg(long, value_name = "head|J", default_value = "head")]
    site: String,
    /// The point, world metres "X,Y,Z" (glTF axes, the floor at y = 0, as `trace` writes paths).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = parse_point)]
    to: DVec3,
    /// Also face this direction "X,Y,Z" (world, any length): the site's frame +Z (forward at rest) is to
    /// point along it; the JSON's "angle" is the degrees left between the two.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = parse_point)]
    orient: Option<DVec3>,
    #[command(flatten)]
    rig: RigArg,
    /// Start from this pose (the JSON `bend --json` prints) instead of the rest pose.
    #[arg(long, value_name = "POSE.json")]
    current: Option<std::path::PathBuf>,
    /// One end of the active range: joint name or index (default: the first joint).
    #[arg(long, value_name = "J")]
    from: Option<String>,
    /// The other end of the active range (bend's --to; default: the last joint).
    #[arg(long, value_name = "J")]
    through: Option<String>,
    /// Joint where the movement begins (default: the middle of the range).
    #[arg(long, value_name = "J")]
    initiator: Option<String>,
    /// Joint that resists the movement (default: none).
    #[arg(long, value_name = "J")]
    resistor: Option<String>,
    /// Degree of resistance in [0, 1] (default 0).
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    resistance: Option<f64>,
    /// Interpolate through the rest position (yes, the default) or between the limits only (no).
    #[arg(long, value_name = "yes|no", value_parser = spinerig::bend::parse_yes_no)]
    zero_interp: Option<bool>,
    #[command(flatten)]
    ext: ExtensionSpec,
    /// Print JSON: {"target": [F, A, L], "distance", "site": [x, y, z], "to", "facing", ["orient", "angle",] "site_name", "reached", "joints"}.
    #[arg(long)]
    json: bool,
}

/// What `reach --json` prints, in this order.
#[derive(serde::Serialize)]
struct ReachDoc<'a> {
    target: [f64; 3],
    distance: f64,
    site: [f64; 3],
    to: [f64; 3],
    facing: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    orient: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle: Option<f64>,
    site_name: &'a str,
    reached: spinerig::bend::Reached,
    joints: Vec<spinerig::pose::NamedAngles>,
}

/// Parses `X,Y,Z` metres.
fn parse_point(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| format!("`{s}` is not X,Y,Z in metres, e.g. 0,1.6,0.3"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(DVec3::new(x, y, z)),
        _ => Err(format!("`{s}` is not three finite numbers X,Y,Z in metres, e.g. 0,1.6,0.3")),
    }
}

pub fn run(c: ReachCli) -> Result<()> {
    let rig = c.rig.load()?;
    let current = match &c.current {
        None => rig.rest_pose(),
        Some(p) => spinerig::pose::PoseDoc::read_angles(&spinerig::io::read_text(p)?, &p.display().to_string(), &rig)?,
    };
    let spec = BendSpec {
        from: c.from,
        to: c.through,
        initiator: c.initiator,
        resistor: c.resistor,
        resistance: c.resistance,
        zero_interp: c.zero_interp,
        ext: c.ext,
    };
    let params = spec.resolve(&rig, Angles::ZERO, Source::Arguments, &FieldPath::root()).map_err(|e| rename_to(e.into()))?;
    let r = spinerig::reach::reach(&rig, &current, &params, &Goal::point(c.site.as_str(), c.to).facing(c.orient), Source::Arguments)?;
    if c.json {
        let doc = ReachDoc {
            target: r.target.to_array(),
            distance: r.distance,
            site: r.site.to_array(),
            to: r.to.to_array(),
            facing: r.facing.to_array(),
            orient: c.orient.map(|o| o.normalize().to_array()),
            angle: r.angle,
            site_name: &r.site_name,
            reached: r.bend.reached,
            joints: name_angles(&rig, &r.bend.joints),
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        let t = r.target;
        println!("target (flexion, axial, lateral): {:.3}, {:.3}, {:.3} degrees", t.flexion, t.axial, t.lateral);
        println!(
            "{} at {:.4}, {:.4}, {:.4} m; {:.4} m from the point ({} bends evaluated)",
            r.site_name, r.site.x, r.site.y, r.site.z, r.distance, r.evaluations
        );
        if let Some(a) = r.angle {
            let f = r.facing;
            println!("facing {:.4}, {:.4}, {:.4}; {a:.3} degrees from the direction asked", f.x, f.y, f.z);
        }
    }
    Ok(())
}

/// The range's far end is `--through` here (`--to` is the point): words a library problem about `to`
/// so.
fn rename_to(e: anyhow::Error) -> anyhow::Error {
    match e.downcast::<spinerig::Error>() {
        Ok(spinerig::Error::Invalid { input, problems }) => {
            let problems = problems
                .into_iter()
                .map(|p| if p.path.head() == "to" { spinerig::error::Problem { path: FieldPath::from("through"), ..p } } else { p })
                .collect();
            spinerig::Error::Invalid { input, problems }.into()
        }
        Ok(other) => other.into(),
        Err(e) => e,
    }
}
