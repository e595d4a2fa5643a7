//! spinerig: the kinematic spine and torso model of Monheit & Badler (1991, "A Kinematic Model of the
//! Human Spine and Torso", IEEE CG&A 11(2)) as a library.
//!
//! Data flow: [`rig`] (the spine database) → [`bend`](mod@bend) (the Bendspine solver) → [`pose`] (joint
//! angles and forward kinematics) → [`torso`] (the skinned mesh), [`corrective`] (its volume-preserving
//! morph targets), [`relax`] (pose-space correctives of the folds left) and [`breath`] (its breathing shape) → [`clip`] (keyed moves baked frame by frame) → [`asset`] (what writers read) →
//! [`export`] (one writer per format, through [`io::write_atomic`]). [`trace`] draws site paths, [`reach`] finds the target that brings a site to a point, [`batch`]
//! runs many assets in parallel, [`report`] formats tables and [`error`] is the one error type. This
//! library never sees argv; `main.rs` and `cli/` are a thin CLI over it. See ARCHITECTURE.md.

pub mod asset;
pub mod batch;
pub mod bend;
pub mod bind;
pub mod bind_gltf;
pub mod body;
pub mod breath;
pub mod character;
pub mod clip;
pub mod corrective;
pub mod error;
pub mod export;
pub mod io;
pub mod limits;
pub mod meshcheck;
pub mod pose;
pub mod reach;
pub mod relax;
pub mod report;
pub mod retarget;
pub mod rig;
pub mod show;
pub mod torso;
pub mod torso_cut;
pub mod trace;

pub use bend::{BendParams, BendResult, BendSpec, bend};
pub use error::{Error, Result};
pub use rig::{Angles, Dof, Rig};
