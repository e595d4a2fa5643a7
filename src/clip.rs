//! Clips: the paper's Movespine driving Bendspine over time. A clip is a list of keys in time; each key
//! holds moves, each a bend of a range of joints towards a goal (the range's sums, as `target` or as an
//! `offset` from its rest sums). [`bake`] samples it at a fixed rate into an [`Animation`], solving every
//! frame from the previous frame's pose; key poses are reached exactly whatever the rate, and a goal out
//! of its range's reach is an error, never clamped. File format and motion rules:
//! docs/design/clips.md.

use std::path::Path;

use glam::Quat;
use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

use crate::bend::{BendParams, BendSpec, bend};
use crate::error::{Error, FieldPath, Kind, Problem, Result, Source};
use crate::pose::joint_rotation;
use crate::reach::Goal;
use crate::rig::{Angles, Dof, PerDof, Rig, sums};

/// Names of the built-in clips (the paper's examples), shipped as `rigs/clips/<name>.json`.
pub const BUILTIN_CLIPS: [&str; 3] = ["breathing", "roll", "circle"];

/// Default baking rate, frames per second.
pub const DEFAULT_FPS: u32 = 30;

/// Largest accepted rate, frames per second.
pub const MAX_FPS: u32 = 1000;

/// Default limit on the frames of one run (about 4.6 hours at 60 fps); the limit in force is
/// [`limits::get().frames`](crate::limits::Limits::frames).
pub const MAX_FRAMES: usize = crate::limits::Limits::DEFAULT.frames;

/// Shortest cycle a clip may have, seconds.
pub const MIN_CYCLE: f64 = 0.001;

/// Tolerance, degrees, within which a frame's sum must equal its target (ARCHITECTURE.md, "Conventions", allows 0.01°).
pub const FRAME_TOLERANCE: f64 = 1e-6;

/// Times closer than this, seconds, count as equal (key times against frame times).
const TIME_EPS: f64 = 1e-9;

/// How errors name a clip given as `spec`: `built-in clip NAME` or the file path.
pub fn source_label(spec: &str) -> String {
    if builtin_text(spec).is_some() { format!("built-in clip {spec}") } else { spec.to_string() }
}

/// The JSON text of a built-in clip.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    match name {
        "breathing" => Some(include_str!("../rigs/clips/breathing.json")),
        "roll" => Some(include_str!("../rigs/clips/roll.json")),
        "circle" => Some(include_str!("../rigs/clips/circle.json")),
        _ => None,
    }
}

/// How a move's goal travels from the previous key to its key.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// `s(u) = u`: constant speed.
    #[default]
    Linear,
    /// `s(u) = 3u² − 2u³`: starts and stops at rest speed at every key.
    Smooth,
}

impl Interpolation {
    /// The eased fraction `s(u)` for a time fraction `u` in `[0, 1]`.
    pub fn ease(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Interpolation::Linear => u,
            Interpolation::Smooth => u * u * (3.0 - 2.0 * u),
        }
    }
}

/// Per-DOF degrees where each DOF may be left out (it then holds).
pub type PartialAngles = PerDof<Option<f64>>;

/// One move of a key: a bend of the range `from..=to` towards a goal (see the module documentation).
/// In JSON the bend parameters sit beside `target`/`offset` in the same object; any other key is an
/// error.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Move {
    /// The bend's range, initiator, resistor, resistance and zero interpolation.
    #[serde(flatten)]
    pub bend: BendSpec,
    /// Goal as the range's absolute sums, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<PartialAngles>,
    /// Goal as degrees away from the range's rest sums.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offset: Option<PartialAngles>,
    /// Goal as a point a site is to reach: the range's sums of the [`crate::reach`] target, found when the
    /// clip is planned (from the rest pose, every other joint at rest).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reach: Option<ReachGoal>,
    /// A joint name: the move applies only on a rig that has a joint of this name and is left out on
    /// any other (a neck move in a clip that also plays on rigs without a neck).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub when_rig_has: Option<String>,
}

/// A reach goal of a move: bring `site` (`head` or a joint) to `to` (world metres, as `trace` writes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachGoal {
    /// `head` or a joint name or index.
    pub site: String,
    /// The point, world metres `[x, y, z]`.
    pub to: [f64; 3],
    /// A direction, world `[x, y, z]`, the site is to face as well (see [`crate::reach::Goal::orient`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orient: Option<[f64; 3]>,
}

/// How far, metres, a reach goal's site may end from its point before the move is an error.
pub const REACH_TOLERANCE: f64 = 1e-3;

/// How far, degrees, a reach goal's site may end from facing its `orient` before the move is an error.
pub const REACH_ANGLE_TOLERANCE: f64 = 1.0;

impl Move {
    /// The JSON keys of a move: [`BendSpec::FIELDS`], then the goal's.
    pub const FIELDS: [&'static str; 12] =
        ["from", "to", "initiator", "resistor", "resistance", "zero_interp", "coupling", "coupled_limits", "target", "offset", "reach", "when_rig_has"];

    /// Exactly one goal, naming at least one DOF, every value finite; `at` is the move's path.
    fn check_goal(&self, at: &FieldPath, out: &mut Vec<Problem>) {
        if let Some(r) = &self.reach {
            if self.target.is_some() || self.offset.is_some() {
                let text = "is given together with `target` or `offset`; give one goal";
                return out.push(Problem::new(at.field("reach"), Kind::Conflict, text));
            }
            if !r.to.iter().all(|v| v.is_finite()) {
                out.push(Problem::new(at.field("reach").field("to"), Kind::NotFinite, "is not a finite point; give [x, y, z] in metres"));
            }
            if let Some(o) = r.orient
                && !(o.iter().all(|v| v.is_finite()) && o.iter().any(|v| *v != 0.0))
            {
                out.push(Problem::new(at.field("reach").field("orient"), Kind::OutOfRange, "is not a direction; give [x, y, z] not all zero, e.g. [0, 0, 1]"));
            }
            return;
        }
        let (field, goal) = match (&self.target, &self.offset) {
            (Some(_), Some(_)) => {
                let text = "is given together with `target`; give one of them (offset from the rest sums, or absolute sums)";
                return out.push(Problem::new(at.field("offset"), Kind::Conflict, text));
            }
            (None, None) => {
                let text = "has neither `target` nor `offset`; give one, e.g. \"offset\": {\"flexion\": 10}";
                return out.push(Problem::new(at.clone(), Kind::Missing, text));
            }
            (Some(t), None) => ("target", t),
            (None, Some(o)) => ("offset", o),
        };
        if Dof::ALL.iter().all(|&d| goal[d].is_none()) {
            out.push(Problem::new(at.field(field), Kind::Missing, "names no degree of freedom; give at least one of flexion, axial, lateral"));
        }
        for d in Dof::ALL {
            if let Some(v) = goal[d]
                && !v.is_finite()
            {
                out.push(Problem::new(
                    at.field(field).field(d.name()),
                    Kind::NotFinite,
                    format!("{} is not a finite number of degrees", crate::show::short(v)),
                ));
            }
        }
    }

    /// The goal and the name of its field (`target` or `offset`); `None` before validation.
    fn goal(&self) -> Option<(&'static str, &PartialAngles)> {
        match (&self.target, &self.offset) {
            (Some(t), None) => Some(("target", t)),
            (None, Some(o)) => Some(("offset", o)),
            _ => None,
        }
    }
}

impl<'de> Deserialize<'de> for Move {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Move;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a move (an object with a range, bend parameters and a `target` or `offset`)")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Move, A::Error> {
                let mut mv = Move::default();
                while let Some(key) = map.next_key::<String>()? {
                    if key == "reach" {
                        if mv.reach.is_some() {
                            return Err(serde::de::Error::duplicate_field("reach"));
                        }
                        mv.reach = map.next_value()?;
                        continue;
                    }
                    if key == "when_rig_has" {
                        if mv.when_rig_has.is_some() {
                            return Err(serde::de::Error::duplicate_field("when_rig_has"));
                        }
                        mv.when_rig_has = map.next_value()?;
                        continue;
                    }
                    let goal = match key.as_str() {
                        "target" => &mut mv.target,
                        "offset" => &mut mv.offset,
                        _ if mv.bend.read_field(&key, &mut map)? => continue,
                        _ => return Err(serde::de::Error::unknown_field(&key, &Move::FIELDS)),
                    };
                    if goal.is_some() {
                        return Err(serde::de::Error::duplicate_field(if key == "target" { "target" } else { "offset" }));
                    }
                    *goal = map.next_value()?;
                }
                Ok(mv)
            }
        }
        d.deserialize_map(V)
    }
}

/// One key: when, and the moves that are to be complete at that time.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Key {
    /// Time of the key, seconds from the start of the cycle.
    pub time: f64,
    /// Interpolation of the way into this key (default: the clip's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interpolation: Option<Interpolation>,
    /// Moves applied in order.
    pub moves: Vec<Move>,
    /// Weight of the breathing shape at this key, 0 (the built body, breathed out) to 1 (full
    /// inspiration; see [`crate::breath`]), reached like the moves' goals. A key without it holds the
    /// value before it; a clip where no key has it animates no breathing shape.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breath: Option<f64>,
}

/// A clip as read from a file (see the module documentation for the format).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clip {
    /// Name (the animation's name); defaults to the file's stem or the built-in's name.
    #[serde(default)]
    pub name: String,
    /// One line saying what the clip does.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Cycle length, seconds (default: the last key's time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Preferred baking rate, frames per second (default [`DEFAULT_FPS`]; `bake --fps` overrides).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
    /// Default interpolation between keys.
    #[serde(default)]
    pub interpolation: Interpolation,
    /// Keys in increasing time.
    pub keys: Vec<Key>,
}

impl Clip {
    /// A built-in clip by name (one of [`BUILTIN_CLIPS`]).
    pub fn builtin(name: &str) -> Result<Clip> {
        let text = builtin_text(name)
            .ok_or_else(|| Error::at(Source::Arguments, "clip", Kind::Unknown, format!("`{name}` is not a built-in clip ({})", BUILTIN_CLIPS.join(", "))))?;
        Clip::from_json(text, &format!("built-in clip {name}"), name)
    }

    /// Resolves a CLIP argument: a built-in name, else a path to a clip file.
    pub fn resolve(spec: &str) -> Result<Clip> {
        if builtin_text(spec).is_some() {
            return Clip::builtin(spec);
        }
        let path = Path::new(spec);
        if path.exists() {
            return Clip::load(path);
        }
        Err(Error::at(
            Source::Arguments,
            "clip",
            Kind::Unknown,
            format!("`{spec}` is neither a built-in clip ({}) nor an existing file; give one of those names or a clip file's path", BUILTIN_CLIPS.join(", ")),
        ))
    }

    /// Reads and validates a clip file; the name defaults to the file's stem.
    pub fn load(path: &Path) -> Result<Clip> {
        let text = crate::io::read_text(path)?;
        let file = path.display().to_string();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "clip".into());
        Clip::from_json(&text, &file, &stem)
    }

    /// Parses and validates clip JSON; `file` names the source in errors, `default_name` is used when
    /// the clip has no `name`. Errors name the field (`keys[2].moves[0].target.flexion`).
    pub fn from_json(text: &str, file: &str, default_name: &str) -> Result<Clip> {
        let mut clip: Clip = crate::error::from_json(text, file)?;
        if clip.name.trim().is_empty() {
            clip.name = default_name.to_string();
        }
        clip.validate(file)?;
        Ok(clip)
    }

    /// The clip as pretty JSON (the format it is read from).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a clip always serializes")
    }

    /// Checks what can be checked without a rig: keys present and increasing in time, every move with
    /// exactly one finite goal, a positive cycle length and rate. The error lists every problem.
    pub fn validate(&self, file: &str) -> Result<()> {
        let mut out = Vec::new();
        if self.keys.is_empty() {
            out.push(Problem::new("keys", Kind::Missing, "is empty; give at least one key with a `time` and `moves`"));
        }
        if let Some(fps) = self.fps
            && !(fps.is_finite() && fps.fract() == 0.0 && (1.0..=MAX_FPS as f64).contains(&fps))
        {
            out.push(Problem::new(
                "fps",
                Kind::OutOfRange,
                format!("{} must be a whole number of frames per second between 1 and {MAX_FPS}", crate::show::short(fps)),
            ));
        }
        let mut prev: Option<f64> = None;
        for (k, key) in self.keys.iter().enumerate() {
            let at = FieldPath::root().field("keys").index(k);
            if !(key.time.is_finite() && key.time >= 0.0) {
                out.push(Problem::new(at.field("time"), Kind::OutOfRange, format!("{} must be a time in seconds, 0 or more", crate::show::short(key.time))));
            } else if let Some(p) = prev
                && key.time <= p
            {
                out.push(Problem::new(
                    at.field("time"),
                    Kind::Order,
                    format!("{} s is not after keys[{}].time ({} s); key times must increase", crate::show::short(key.time), k - 1, crate::show::short(p)),
                ));
            }
            prev = Some(key.time);
            if key.moves.is_empty() {
                out.push(Problem::new(at.field("moves"), Kind::Missing, "is empty; give at least one move (a range and a `target` or `offset`)"));
            }
            for (m, mv) in key.moves.iter().enumerate() {
                mv.check_goal(&at.field("moves").index(m), &mut out);
                if mv.when_rig_has.as_deref().is_some_and(|j| j.trim().is_empty()) {
                    let text = "is empty; give the name of the joint a rig must have for this move to apply, e.g. \"C0_C1\"";
                    out.push(Problem::new(at.field("moves").index(m).field("when_rig_has"), Kind::Missing, text));
                }
                if mv.reach.is_some() && key.moves.len() > 1 {
                    let text = "shares its key with other moves; a reach move bends the whole spine from the pose before its key, so give it a key of its own";
                    out.push(Problem::new(at.field("moves").index(m).field("reach"), Kind::Conflict, text));
                }
            }
            if let Some(b) = key.breath
                && !(b.is_finite() && (0.0..=1.0).contains(&b))
            {
                let text = format!("{} must be a breathing-shape weight from 0 (breathed out) to 1 (full inspiration)", crate::show::short(b));
                out.push(Problem::new(at.field("breath"), Kind::OutOfRange, text));
            }
        }
        let last = self.keys.last().map(|k| k.time).unwrap_or(0.0);
        let short = crate::show::short;
        match self.duration {
            Some(d) if !(d.is_finite() && d > 0.0) => {
                out.push(Problem::new("duration", Kind::OutOfRange, format!("{} must be a positive number of seconds", short(d))))
            }
            Some(d) if d < last => out.push(Problem::new(
                "duration",
                Kind::OutOfRange,
                format!("{} s ends before the last key ({} s); make it at least {}", short(d), short(last), short(last)),
            )),
            None if last <= 0.0 && !self.keys.is_empty() => {
                out.push(Problem::new("duration", Kind::Missing, "is missing and the only key is at 0 s, so the clip lasts 0 s; give a `duration` in seconds"))
            }
            _ if !self.keys.is_empty() && self.cycle() < MIN_CYCLE => {
                let field = if self.duration.is_some() { "duration".to_string() } else { format!("keys[{}].time", self.keys.len() - 1) };
                let text = format!(
                    "makes a cycle of {} s, shorter than the {MIN_CYCLE} s a clip's cycle may be; give a `duration` of at least {MIN_CYCLE} s",
                    short(self.cycle())
                );
                out.push(Problem::new(field, Kind::OutOfRange, text))
            }
            _ => {}
        }
        Error::check(file, out)
    }

    /// Length of one cycle, seconds.
    pub fn cycle(&self) -> f64 {
        self.duration.unwrap_or_else(|| self.keys.last().map(|k| k.time).unwrap_or(0.0))
    }

    /// The clip's preferred rate, or [`DEFAULT_FPS`].
    pub fn default_fps(&self) -> u32 {
        self.fps.map(|f| f as u32).unwrap_or(DEFAULT_FPS)
    }

    /// Resolves joints and goals against `rig`; `file` names the clip in errors. The error lists every
    /// problem with its key, move and field, e.g. an unknown joint in `keys[1].moves[0].initiator` or a
    /// goal outside what the range reaches.
    pub fn plan(&self, rig: &Rig, file: &str) -> Result<Plan> {
        self.validate(file)?;
        let mut problems = Vec::new();
        let mut keys = Vec::with_capacity(self.keys.len());
        for (k, key) in self.keys.iter().enumerate() {
            let mut moves = Vec::with_capacity(key.moves.len());
            for (m, mv) in key.moves.iter().enumerate() {
                if let Some(j) = &mv.when_rig_has
                    && !rig.joints.iter().any(|joint| joint.name == *j)
                {
                    continue;
                }
                let at = FieldPath::root().field("keys").index(k).field("moves").index(m);
                match mv.bend.resolve(rig, Angles::ZERO, file, &at) {
                    Ok(params) if mv.reach.is_some() => moves.extend(plan_reach(rig, mv, params, &at, file, &mut problems)),
                    Ok(params) => moves.extend(plan_move(rig, key.time, mv, params, &at, &mut problems)),
                    Err(e) => problems.extend(e.problems().iter().cloned()),
                }
            }
            keys.push(PlannedKey { time: key.time, interpolation: key.interpolation.unwrap_or(self.interpolation), moves, breath: key.breath });
        }
        Error::check(file, problems)?;
        Ok(Plan { name: self.name.clone(), file: file.to_string(), cycle: self.cycle(), keys })
    }
}

/// The goal of a validated move with resolved `params` as absolute range sums, or the problems of goals
/// out of the range's reach on `rig` (at `time` s; `at` is the move's path).
fn plan_move(rig: &Rig, time: f64, mv: &Move, params: BendParams, at: &FieldPath, problems: &mut Vec<Problem>) -> Option<PlannedMove> {
    let (a, b) = params.range();
    let (field, goal_in) = mv.goal().expect("validated: exactly one of target/offset");
    let range = &rig.joints[a..=b];
    let mut goal = [None; 3];
    let before = problems.len();
    for d in Dof::ALL {
        let Some(v) = goal_in[d] else { continue };
        let rest: f64 = range.iter().map(|j| j.rest[d]).sum();
        let lo: f64 = range.iter().map(|j| j.limits[d][0]).sum();
        let hi: f64 = range.iter().map(|j| j.limits[d][1]).sum();
        let g = if field == "offset" { rest + v } else { v };
        let eps = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
        if g < lo - eps || g > hi + eps {
            let (reach, unit) = if field == "offset" { ((lo - rest, hi - rest), "offset from rest") } else { ((lo, hi), "sum") };
            problems.push(Problem::new(
                at.field(field).field(d.name()),
                Kind::Unreachable,
                format!(
                    "{}° is out of reach at {} s: joints {}..{} of rig `{}` can only give a {} {unit} in [{:.2}, {:.2}]°; stay within it or widen the range",
                    crate::show::short(v),
                    crate::show::short(time),
                    rig.joints[a].name,
                    rig.joints[b].name,
                    rig.name,
                    d.name(),
                    reach.0,
                    reach.1
                ),
            ));
        }
        goal[d as usize] = Some(g.clamp(lo, hi));
    }
    (problems.len() == before).then(|| PlannedMove { params, goal, field: at.field(field).as_str().to_string(), reach: None })
}

/// A reach move resolved against `rig`: the range's sums of the target that brings the site to the
/// point from the rest pose, or the problem when it cannot come within [`REACH_TOLERANCE`].
fn plan_reach(rig: &Rig, mv: &Move, params: BendParams, at: &FieldPath, file: &str, problems: &mut Vec<Problem>) -> Option<PlannedMove> {
    let goal = mv.reach.as_ref().expect("a reach move");
    let to = glam::DVec3::from_array(goal.to);
    let field = at.field("reach");
    let orient = goal.orient.map(glam::DVec3::from_array);
    let r = match crate::reach::reach(rig, &rig.rest_pose(), &params, &Goal::point(goal.site.as_str(), to).facing(orient), file) {
        Ok(r) => r,
        Err(e) => {
            problems.extend(e.problems().iter().map(|p| p.clone().under(&field)));
            return None;
        }
    };
    if let Some(angle) = r.angle.filter(|a| *a > REACH_ANGLE_TOLERANCE) {
        let text = format!(
            "cannot be faced together with the point: the closest {} comes faces {angle:.1}° away from it, {:.1} mm from the point; change the direction or the point, or widen the range",
            r.site_name,
            r.distance * 1000.0
        );
        problems.push(Problem::new(field.field("orient"), Kind::Unreachable, text));
        return None;
    }
    if r.distance > REACH_TOLERANCE {
        problems.push(Problem::new(
            field.field("to"),
            Kind::Unreachable,
            format!(
                "is out of reach: the closest {} comes is {:.1} mm away, at [{:.4}, {:.4}, {:.4}] m; move the point or widen the range",
                r.site_name,
                r.distance * 1000.0,
                r.site.x,
                r.site.y,
                r.site.z
            ),
        ));
        return None;
    }
    let (a, b) = params.range();
    let range = sums(&r.bend.joints[a..=b]);
    let reach = Some(PlannedReach { site: goal.site.clone(), to, orient, target: r.target });
    Some(PlannedMove { params, goal: range.to_array().map(Some), field: field.as_str().to_string(), reach })
}

/// A reach goal resolved against a rig: the site, the point and the target found from the rest pose.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedReach {
    /// `head` or a joint name or index.
    pub site: String,
    /// The point, world metres.
    pub to: glam::DVec3,
    /// The direction the site is to face, world (any length), if any.
    pub orient: Option<glam::DVec3>,
    /// The whole spine's target that reaches the point from the rest pose, degrees.
    pub target: Angles,
}

/// A move resolved against a rig.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedMove {
    /// Bend parameters (the target is filled in per frame).
    pub params: BendParams,
    /// Goal per DOF as the range's absolute sum, degrees; `None` holds.
    pub goal: [Option<f64>; 3],
    /// The goal's field in the clip file, e.g. `keys[2].moves[0].offset`.
    pub field: String,
    /// For a reach move: the point, re-reached from the pose of the frame before the key (frames are
    /// solved from the previous one, so the key's pose is not the rest pose's bend of `goal`).
    pub reach: Option<PlannedReach>,
}

/// A key resolved against a rig.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedKey {
    /// Time within the cycle, seconds.
    pub time: f64,
    /// Interpolation of the way into this key.
    pub interpolation: Interpolation,
    /// Moves in order.
    pub moves: Vec<PlannedMove>,
    /// Breathing-shape weight at this key (0..1), if the key sets one.
    pub breath: Option<f64>,
}

/// A clip resolved against a rig: what [`run`] plays.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Clip name.
    pub name: String,
    /// Where the clip came from (for errors).
    pub file: String,
    /// Cycle length, seconds.
    pub cycle: f64,
    /// Keys in increasing time.
    pub keys: Vec<PlannedKey>,
}

impl Plan {
    /// Sets, in every move, each extension `spec` gives (unset ones keep the moves' own).
    pub fn set_extensions(&mut self, spec: &crate::bend::ExtensionSpec) {
        for m in self.keys.iter_mut().flat_map(|k| k.moves.iter_mut()) {
            spec.apply_to(&mut m.params.ext);
        }
    }
}

/// How long a bake runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Length {
    /// This many cycles of the clip (at least 1).
    Cycles(u32),
    /// This many seconds, repeating the cycle as needed (a partial last cycle is cut).
    Duration(f64),
}

impl Default for Length {
    fn default() -> Self {
        Length::Cycles(1)
    }
}

/// Where a run's length and rate were set, for messages: the source (`command line`, a manifest's
/// path) and the names it gives the cycles, duration and rate settings there.
#[derive(Clone, Copy, Debug)]
pub struct LengthOrigin<'a> {
    /// The source, e.g. `command line` or a manifest file.
    pub source: &'a str,
    /// Its name for the number of cycles.
    pub cycles: &'a str,
    /// Its name for the duration in seconds.
    pub duration: &'a str,
    /// Its name for the rate.
    pub fps: &'a str,
}

impl LengthOrigin<'static> {
    /// Settings named as the library names them (`cycles`, `duration`, `fps`), from `run`.
    pub const PLAIN: LengthOrigin<'static> = LengthOrigin { source: "run", cycles: "cycles", duration: "duration", fps: "fps" };
}

/// What one run of a clip costs: its frames and the key events it passes (each a solve of its own).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSize {
    /// Frames.
    pub frames: usize,
    /// Key events (each key of each cycle played).
    pub key_events: usize,
}

impl RunSize {
    /// Frames plus key events: what [`Limits::frames`](crate::limits::Limits::frames) bounds.
    pub fn work(&self) -> usize {
        self.frames + self.key_events
    }
}

/// Checks a run of `plan` at `fps` for `length` before any work: the rate, the length and the frames
/// and key events it needs against [`Limits::frames`](crate::limits::Limits::frames). Errors name what
/// set the length: `origin`'s cycles or duration, or the clip's own cycle when one cycle is played.
pub fn check_run(plan: &Plan, fps: u32, length: Length, origin: &LengthOrigin) -> Result<RunSize> {
    let short = crate::show::short;
    let count = crate::show::count;
    if fps == 0 || fps > MAX_FPS {
        return Err(Error::invalid(origin.source, origin.fps, format!("{fps} must be between 1 and {MAX_FPS} frames per second")));
    }
    let seconds = match length {
        Length::Cycles(0) => return Err(Error::invalid(origin.source, origin.cycles, "0 must be at least 1")),
        Length::Cycles(c) => c as f64 * plan.cycle,
        Length::Duration(s) if !(s.is_finite() && s > 0.0) => {
            return Err(Error::invalid(origin.source, origin.duration, format!("{} must be a positive number of seconds", short(s))));
        }
        Length::Duration(s) => s,
    };
    let frames = (seconds * fps as f64).round() + 1.0;
    // Key events the frame loop passes: every key of every cycle up to the last frame's time.
    let end = (frames - 1.0) / fps as f64 + TIME_EPS;
    let events: f64 = plan.keys.iter().filter(|k| k.time <= end).map(|k| ((end - k.time) / plan.cycle).floor() + 1.0).sum();
    let max = crate::limits::get().frames;
    if frames + events > max as f64 {
        let work = match events {
            0.0 => format!("{} frames", count(frames)),
            1.0 => format!("{} frames and 1 key event", count(frames)),
            _ => format!("{} frames and {} key events", count(frames), count(events)),
        };
        let tail = format!("more than the {max} one run may have (limit `frames`)");
        return Err(match length {
            Length::Cycles(1) => Error::invalid(
                &plan.file,
                "duration",
                format!("{} s (one cycle) at {fps} fps needs {work}, {tail}; shorten the clip or lower the rate", short(plan.cycle)),
            ),
            Length::Cycles(c) => Error::invalid(
                origin.source,
                origin.cycles,
                format!(
                    "{c} × the {} s cycle of clip {} at {fps} fps needs {work}, {tail}; ask for fewer cycles",
                    short(plan.cycle),
                    crate::show::quoted(&plan.name)
                ),
            ),
            Length::Duration(s) => Error::invalid(
                origin.source,
                origin.duration,
                format!("{} s of clip {} at {fps} fps needs {work}, {tail}; ask for a shorter duration", short(s), crate::show::quoted(&plan.name)),
            ),
        });
    }
    Ok(RunSize { frames: frames as usize, key_events: events as usize })
}

/// Checks that runs together (every clip of one asset) stay within
/// [`Limits::frames`](crate::limits::Limits::frames); `source` names where they were asked for.
pub fn check_total(sizes: &[RunSize], source: &str) -> Result<()> {
    let total: usize = sizes.iter().map(RunSize::work).sum();
    let max = crate::limits::get().frames;
    if total > max {
        return Err(Error::invalid(
            source,
            "clips",
            format!(
                "{} clips together need {total} frames and key events, more than the {max} one run may have (limit `frames`); bake them in separate runs",
                sizes.len()
            ),
        ));
    }
    Ok(())
}

/// One sampled frame of a clip.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// Frame index, from 0.
    pub index: usize,
    /// Total number of frames of this run.
    pub count: usize,
    /// Time, seconds (`index / fps`).
    pub time: f64,
    /// Joint angles, degrees, rig order.
    pub pose: &'a [Angles],
    /// The whole spine's target sums at this frame, degrees; `sums(pose)` equals it within
    /// [`FRAME_TOLERANCE`].
    pub target: Angles,
    /// The breathing-shape weight at this frame (0..1), `None` when no key of the clip sets one.
    pub breath: Option<f64>,
}

/// Plays `plan` on `rig` at `fps` for `length`, calling `each` with every frame in order (streaming:
/// only the current pose is kept). Each frame is solved from the previous one (see the module
/// documentation). Errors if a move fails to reach its goal, naming the clip's key, move and field.
pub fn run(rig: &Rig, plan: &Plan, fps: u32, length: Length, mut each: impl FnMut(Frame) -> Result<()>) -> Result<()> {
    let count = check_run(plan, fps, length, &LengthOrigin::PLAIN)?.frames;
    let nk = plan.keys.len();
    let time_of = |ev: usize| plan.keys[ev % nk].time + (ev / nk) as f64 * plan.cycle;
    let mut pose = rig.rest_pose();
    let mut ev = 0usize; // the next key event (key ev % nk of cycle ev / nk)
    let mut seg_t = 0.0; // when the way into event `ev` started
    let mut seg_start = range_sums(rig, plan, &plan.keys[0], &pose)?;
    // The breathing weight: starts at the first value a key sets, eased like the moves towards the
    // next key's value (held where a key sets none).
    let first_breath = plan.keys.iter().find_map(|k| k.breath);
    let mut breath = first_breath.unwrap_or(0.0);
    let mut seg_breath = breath;
    for f in 0..count {
        let t = f as f64 / fps as f64;
        let mut target = sums(&pose);
        while time_of(ev) <= t + TIME_EPS {
            let key = &plan.keys[ev % nk];
            target = apply(rig, plan, key, &mut pose, &seg_start, 1.0, time_of(ev))?;
            breath = key.breath.unwrap_or(breath);
            seg_breath = breath;
            seg_t = time_of(ev);
            ev += 1;
            seg_start = range_sums(rig, plan, &plan.keys[ev % nk], &pose)?;
        }
        let te = time_of(ev);
        if t > seg_t + TIME_EPS {
            let key = &plan.keys[ev % nk];
            let s = key.interpolation.ease((t - seg_t) / (te - seg_t));
            target = apply(rig, plan, key, &mut pose, &seg_start, s, t)?;
            breath = seg_breath + s * (key.breath.unwrap_or(seg_breath) - seg_breath);
        }
        each(Frame { index: f, count, time: t, pose: &pose, target, breath: first_breath.map(|_| breath) })?;
    }
    Ok(())
}

/// Where a reach move's segment starts: the pose and the target that reaches the point from it.
type ReachStart = Option<(Vec<Angles>, Angles)>;

/// Per move of `key`, the current sums of its range (degrees) and, for a reach move, the pose and the
/// target that brings its site to its point from that pose.
fn range_sums(rig: &Rig, plan: &Plan, key: &PlannedKey, pose: &[Angles]) -> Result<Vec<(Angles, ReachStart)>> {
    key.moves
        .iter()
        .map(|m| {
            let (a, b) = m.params.range();
            let start = match &m.reach {
                Some(r) => {
                    let found = crate::reach::reach(rig, pose, &m.params, &Goal::point(r.site.as_str(), r.to).facing(r.orient).seeded(r.target), plan.file.as_str())?;
                    if found.distance > REACH_TOLERANCE || found.angle.is_some_and(|a| a > REACH_ANGLE_TOLERANCE) {
                        return Err(Error::at(
                            plan.file.as_str(),
                            FieldPath::from(m.field.as_str()).field("to"),
                            Kind::Unreachable,
                            format!(
                                "could not be reached from the pose before its key: the {} stops {:.1} mm from it{} on rig `{}`; move the point or widen the range",
                                found.site_name,
                                found.distance * 1000.0,
                                found.angle.map_or(String::new(), |a| format!(", facing {a:.1}° away from its `orient`")),
                                rig.name
                            ),
                        ));
                    }
                    Some((pose.to_vec(), found.target))
                }
                None => None,
            };
            Ok((sums(&pose[a..=b]), start))
        })
        .collect()
}

/// Applies the moves of `key` at eased fraction `s` of the way from `start` (range sums at the start of
/// the segment) to their goals; returns the whole spine's target after the last move.
fn apply(rig: &Rig, plan: &Plan, key: &PlannedKey, pose: &mut Vec<Angles>, start: &[(Angles, ReachStart)], s: f64, t: f64) -> Result<Angles> {
    let mut target = sums(pose);
    for (m, mv) in key.moves.iter().enumerate() {
        let (a, b) = mv.params.range();
        let whole = sums(pose);
        let range = sums(&pose[a..=b]);
        let mut params = mv.params.clone();
        for d in Dof::ALL {
            let goal = match mv.goal[d as usize] {
                Some(g) => start[m].0[d] + s * (g - start[m].0[d]),
                None => range[d],
            };
            params.target[d] = whole[d] - range[d] + goal;
        }
        // With coupling, a move naming no axial goal lets the axial sum follow the coupling.
        params.ext.free_axial = params.ext.coupling && mv.goal[Dof::Axial as usize].is_none();
        // A reach move bends from its segment's first pose towards the target found there, so that at
        // its key the site is where the reach search put it.
        let from: &[Angles] = match &start[m].1 {
            Some((pose0, target)) => {
                let t0 = sums(pose0);
                params.target = Angles::from_fn(|d| t0[d] + s * (target[d] - t0[d]));
                pose0
            }
            None => pose,
        };
        let r = bend(rig, from, &params)?;
        params.target = r.target;
        for d in Dof::ALL {
            if (r.sum[d] - params.target[d]).abs() > FRAME_TOLERANCE {
                return Err(Error::at(
                    plan.file.as_str(),
                    FieldPath::from(mv.field.as_str()).field(d.name()),
                    Kind::Unreachable,
                    format!(
                        "could not be reached at {t:.3} s: the spine's {} sum is {:.4}° for a target of {:.4}° (reach {:.2}°) on rig `{}`; lower the goal or widen the range",
                        d.name(),
                        r.sum[d],
                        params.target[d],
                        r.capacity[d],
                        rig.name
                    ),
                ));
            }
        }
        *pose = r.joints;
        target = params.target;
    }
    Ok(target)
}

/// One baked clip: every rig joint keyed at every frame, key `k` at time `k / fps` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct Animation {
    /// Clip name (the glTF animation / USD SkelAnimation name).
    pub name: String,
    /// Keys per second.
    pub fps: u32,
    /// Target sums per key, degrees (written as glTF `extras.spinerig.targets`).
    pub targets: Vec<Angles>,
    /// Local joint rotations, frame-major: `rotations[k * joints + j]` is rig joint `j` (top to bottom) at
    /// key `k`; unit quaternions, sign-continuous per joint (`dot(key k, key k-1) >= 0`).
    pub rotations: Vec<Quat>,
    /// Number of rig joints per frame.
    pub joints: usize,
    /// The breathing-shape weight per key (0..1, see [`crate::breath`]), or empty when the clip
    /// animates no breathing.
    pub breath: Vec<f32>,
}

impl Animation {
    /// Number of keys.
    pub fn frames(&self) -> usize {
        self.targets.len()
    }

    /// The joint rotations of key `k`, rig order.
    pub fn frame(&self, k: usize) -> &[Quat] {
        &self.rotations[k * self.joints..(k + 1) * self.joints]
    }

    /// Duration from the first to the last key, seconds.
    pub fn duration(&self) -> f64 {
        (self.frames().saturating_sub(1)) as f64 / self.fps as f64
    }
}

/// Bakes `clip` on `rig` at `fps` for `length` into an [`Animation`]: every rig joint keyed at every
/// frame (`pose::joint_rotation` as f32, sign-continuous per joint), one target per frame.
/// `progress(done, total)` is called after every frame. Memory: 16 bytes per joint-frame plus 24 per
/// frame, reserved up front; no per-frame pose is kept.
pub fn bake(rig: &Rig, clip: &Clip, fps: u32, length: Length, progress: &mut dyn FnMut(usize, usize)) -> Result<Animation> {
    let file = clip.name.clone();
    bake_plan(rig, &clip.plan(rig, &file)?, fps, length, progress)
}

/// [`bake`] of an already resolved plan.
pub fn bake_plan(rig: &Rig, plan: &Plan, fps: u32, length: Length, progress: &mut dyn FnMut(usize, usize)) -> Result<Animation> {
    let n = rig.joints.len();
    let count = check_run(plan, fps, length, &LengthOrigin::PLAIN)?.frames;
    let mut anim =
        Animation { name: plan.name.clone(), fps, targets: Vec::with_capacity(count), rotations: Vec::with_capacity(count * n), joints: n, breath: Vec::new() };
    run(rig, plan, fps, length, |fr| {
        let base = anim.rotations.len();
        for (j, a) in fr.pose.iter().enumerate() {
            let mut q = joint_rotation(*a).as_quat();
            if base >= n && anim.rotations[base - n + j].dot(q) < 0.0 {
                q = -q;
            }
            anim.rotations.push(q);
        }
        anim.targets.push(fr.target);
        if let Some(b) = fr.breath {
            anim.breath.push(b as f32);
        }
        progress(fr.index + 1, fr.count);
        Ok(())
    })?;
    Ok(anim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::rotation_angles;

    fn rig() -> Rig {
        Rig::default_rig()
    }

    fn clip(json: &str) -> Result<Clip> {
        Clip::from_json(json, "test.json", "test")
    }

    fn err(json: &str) -> String {
        clip(json).and_then(|c| c.plan(&rig(), "test.json").map(|_| ())).unwrap_err().to_string()
    }

    #[test]
    fn baked_rotations_sum_to_targets_and_stay_sign_continuous() {
        let r = rig();
        for name in BUILTIN_CLIPS {
            let a = bake(&r, &Clip::builtin(name).unwrap(), 24, Length::Cycles(2), &mut |_, _| {}).unwrap();
            for k in 0..a.frames() {
                let s = sums(&a.frame(k).iter().map(|q| rotation_angles(q.as_dquat())).collect::<Vec<_>>());
                for d in Dof::ALL {
                    assert!((s[d] - a.targets[k][d]).abs() < 0.01, "{name} key {k} {}: {} vs {}", d.name(), s[d], a.targets[k][d]);
                }
                if k > 0 {
                    for j in 0..a.joints {
                        assert!(a.frame(k)[j].dot(a.frame(k - 1)[j]) >= 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn key_goals_are_reached_exactly_at_key_times_and_first_frame_is_rest() {
        let r = rig();
        let c = clip(
            r#"{"keys":[{"time":0.5,"moves":[{"offset":{"flexion":20}}]},{"time":1.25,"moves":[{"from":"C7_T1","to":"T8_T9","offset":{"lateral":-10}}]}]}"#,
        )
        .unwrap();
        let plan = c.plan(&r, "t").unwrap();
        let rest = r.rest_sums();
        // 7 fps: neither 0.5 s nor 1.25 s is a frame time, so keys are reached in sub-steps.
        let mut last = None;
        run(&r, &plan, 7, Length::Cycles(1), |f| {
            if f.index == 0 {
                assert_eq!(f.pose, r.rest_pose().as_slice());
            }
            let s = sums(f.pose);
            for d in Dof::ALL {
                assert!((s[d] - f.target[d]).abs() <= FRAME_TOLERANCE);
            }
            last = Some(s);
            Ok(())
        })
        .unwrap();
        let s = last.unwrap();
        assert!((s.flexion - (rest.flexion + 20.0)).abs() < 1e-6);
        // the second key only moves the upper range's lateral sum.
        assert!((s.lateral - -10.0).abs() < 1e-6);
    }

    #[test]
    fn frames_are_solved_incrementally_so_zero_interp_no_is_path_dependent() {
        // Down with the initiator at the top, up with it at the bottom: back at the same sum, a different pose.
        let r = rig();
        let c = clip(
            r#"{"keys":[
            {"time":1,"moves":[{"initiator":"C7_T1","zero_interp":"no","offset":{"flexion":60}}]},
            {"time":2,"moves":[{"initiator":"L5_S1","zero_interp":false,"offset":{"flexion":0}}]}]}"#,
        )
        .unwrap();
        let a = bake(&r, &c, 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
        let end: Vec<Angles> = a.frame(a.frames() - 1).iter().map(|q| rotation_angles(q.as_dquat())).collect();
        assert!((sums(&end).flexion - r.rest_sums().flexion).abs() < 1e-3);
        let dev: f64 = end.iter().zip(r.rest_pose()).map(|(e, x)| (e.flexion - x.flexion).abs()).sum();
        assert!(dev > 1.0, "pose returned to rest ({dev}°): the solve is not path dependent");
    }

    #[test]
    fn cycles_and_duration_set_the_frame_count() {
        let r = rig();
        let c = Clip::builtin("breathing").unwrap();
        let a = bake(&r, &c, 10, Length::Cycles(3), &mut |_, _| {}).unwrap();
        assert_eq!(a.frames(), 151);
        let a = bake(&r, &c, 10, Length::Duration(7.0), &mut |_, _| {}).unwrap();
        assert_eq!(a.frames(), 71);
        let mut calls = 0;
        bake(&r, &c, 10, Length::Cycles(1), &mut |d, t| {
            calls += 1;
            assert!(d <= t && t == 51);
        })
        .unwrap();
        assert_eq!(calls, 51);
    }

    #[test]
    fn smooth_eases_and_linear_does_not() {
        assert_eq!(Interpolation::Linear.ease(0.25), 0.25);
        assert!((Interpolation::Smooth.ease(0.25) - 0.15625).abs() < 1e-12);
        assert_eq!(Interpolation::Smooth.ease(0.5), 0.5);
        assert_eq!(Interpolation::Smooth.ease(1.0), 1.0);
    }

    #[test]
    fn validation_names_file_key_and_field() {
        let cases: &[(&str, &str)] = &[
            (r#"{"keys":[]}"#, "`keys` is empty"),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{"flexion":1}}]},{"time":1,"moves":[{"offset":{"flexion":2}}]}]}"#, "`keys[1].time`"),
            (r#"{"keys":[{"time":2,"moves":[{"offset":{"flexion":1}}]},{"time":1,"moves":[{"offset":{"flexion":2}}]}]}"#, "`keys[1].time`"),
            (r#"{"fps":0,"keys":[{"time":1,"moves":[{"offset":{"flexion":1}}]}]}"#, "`fps`"),
            (r#"{"fps":-30,"keys":[{"time":1,"moves":[{"offset":{"flexion":1}}]}]}"#, "`fps`"),
            (r#"{"keys":[{"time":1,"moves":[{"from":"X9_Y9","offset":{"flexion":1}}]}]}"#, "keys[0].moves[0].from"),
            (
                r#"{"keys":[{"time":1,"moves":[{"initiator":"T1_T2","offset":{"flexion":1}}]},{"time":2,"moves":[{"to":"T4_T5","resistor":"L5_S1","offset":{"flexion":1}}]}]}"#,
                "keys[1].moves[0].resistor",
            ),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{"flexion":"x"}}]}]}"#, "`keys[0].moves[0].offset.flexion`"),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{"flexion":1e999}}]}]}"#, "keys[0].moves[0].offset.flexion"),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{"flexion":1},"speed":2}]}]}"#, "keys[0].moves[0]"),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{"flexion":1},"target":{"flexion":1}}]}]}"#, "`keys[0].moves[0].offset`"),
            (r#"{"keys":[{"time":1,"moves":[{"from":"T1_T2"}]}]}"#, "`keys[0].moves[0]`"),
            (r#"{"keys":[{"time":1,"moves":[{"offset":{}}]}]}"#, "`keys[0].moves[0].offset`"),
            (r#"{"keys":[{"time":1,"moves":[]}]}"#, "`keys[0].moves`"),
            (r#"{"keys":[{"time":"1","moves":[]}]}"#, "`keys[0].time`"),
            (r#"{"keys":[{"time":1,"moves":[{"zero_interp":"maybe","offset":{"flexion":1}}]}]}"#, "keys[0].moves[0].zero_interp"),
            (r#"{"keys":[{"time":1,"moves":[{"resistance":1.5,"offset":{"flexion":1}}]}]}"#, "`keys[0].moves[0].resistance`"),
            (r#"{"keys":[{"time":0,"moves":[{"offset":{"flexion":1}}]}]}"#, "`duration`"),
            (r#"{"duration":1,"keys":[{"time":2,"moves":[{"offset":{"flexion":1}}]}]}"#, "`duration`"),
            (r#"{"keys":[{"time":1,"moves":[{"from":"C7_T1","to":"T2_T3","offset":{"flexion":40}}]}]}"#, "`keys[0].moves[0].offset.flexion`"),
            (r#"{"keys":[{"time":1,"moves":[{"target":{"axial":500}}]}]}"#, "`keys[0].moves[0].target.axial`"),
            (r#"{"keys": [ {"time": 1, "moves": [ }"#, "test.json"),
        ];
        for (json, want) in cases {
            let e = err(json);
            assert!(e.starts_with("test.json") || e.contains("test.json"), "{json}: {e}");
            assert!(e.contains(want), "{json}: `{e}` lacks `{want}`");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn move_keys_are_the_bend_parameters_then_the_goal() {
        assert_eq!(Move::FIELDS[..8], BendSpec::FIELDS);
        assert_eq!(Move::FIELDS[8..], ["target", "offset", "reach", "when_rig_has"]);
        let m: Move = serde_json::from_str(r#"{"from":"T1_T2","zero_interp":"NO","resistance":0.5,"offset":{"axial":3}}"#).unwrap();
        assert_eq!(m.bend.from.as_deref(), Some("T1_T2"));
        assert_eq!(m.bend.zero_interp, Some(false));
        assert_eq!(m.offset, Some(PartialAngles::new(None, Some(3.0), None)));
        for (json, want) in [
            (r#"{"offset":{"axial":3},"speed":1}"#, "unknown field `speed`"),
            (r#"{"from":"T1_T2","from":"T2_T3","offset":{"axial":3}}"#, "duplicate field `from`"),
            (r#"{"offset":{"axial":3},"offset":{"axial":4}}"#, "duplicate field `offset`"),
            (r#"{"offset":{"axial":3,"twist":1}}"#, "unknown field `twist`"),
        ] {
            let e = serde_json::from_str::<Move>(json).unwrap_err().to_string();
            assert!(e.contains(want), "{json}: {e}");
        }
    }

    #[test]
    fn unreachable_goal_names_the_reach() {
        let e = err(r#"{"keys":[{"time":1,"moves":[{"from":"C7_T1","to":"T2_T3","offset":{"flexion":40}}]}]}"#);
        assert!(e.contains("out of reach") && e.contains("C7_T1..T2_T3") && e.contains("adult-average"), "{e}");
    }

    #[test]
    fn a_move_when_rig_has_applies_only_on_rigs_with_that_joint() {
        let text = r#"{"keys":[{"time":1,"moves":[
            {"offset":{"flexion":4}},
            {"when_rig_has":"C0_C1","from":"0","to":"C6_C7","offset":{"flexion":5}}]}]}"#;
        let c = clip(text).unwrap();
        // Left out on a rig without C0_C1 (its other names, C6_C7 here, are not even looked up) ...
        let plan = c.plan(&rig(), "test.json").unwrap();
        assert_eq!(plan.keys[0].moves.len(), 1);
        // ... and applied on one that has it: a 3-joint rig named like the top of a neck.
        let mut neck = rig();
        neck.joints.truncate(3);
        for (j, name) in neck.joints.iter_mut().zip(["C0_C1", "C6_C7", "C7_T1"]) {
            j.name = name.to_string();
        }
        let plan = c.plan(&neck, "test.json").unwrap();
        assert_eq!(plan.keys[0].moves.len(), 2);
        assert_eq!(plan.keys[0].moves[1].params.range(), (0, 1));
        // Where it applies, its names are checked as any move's.
        let bad = clip(&text.replace("\"C6_C7\"", "\"C6_C8\"")).unwrap();
        assert!(bad.plan(&neck, "test.json").unwrap_err().to_string().contains("keys[0].moves[1].to"));
        let e = clip(&text.replace("\"C0_C1\"", "\" \"")).unwrap_err().to_string();
        assert!(e.contains("keys[0].moves[1].when_rig_has") && e.contains("is empty"), "{e}");
    }

    #[test]
    fn builtin_files_round_trip() {
        for name in BUILTIN_CLIPS {
            let c = Clip::builtin(name).unwrap();
            let again = Clip::from_json(&c.to_json(), "again", "x").unwrap();
            assert_eq!(c, again);
        }
    }
}
