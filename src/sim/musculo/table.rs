//! A musculoskeletal body written out in a profile: the joints with the
//! links they turn, and the muscles with their moment arms by joint name.
//! [`BodyTable`] is the raw serde form (inside a simulator's `[sim.NAME]`
//! table); [`BodyTable::to_params`] checks it into [`BodyParams`], with
//! errors that name the file and the field (`sim.NAME.muscles[3].moment_arm_m.elbow_flexion`).

use std::collections::BTreeMap;

use serde::Deserialize;

use super::chain::{Chain, LinkSpec};
use super::{BodyParams, MuscleSpec};
use crate::profile::{FieldChecker, ProfileError};

/// One joint and the link it turns, as a profile writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTable {
    /// The joint's name; muscles name it in their `moment_arm_m`.
    pub name: String,
    /// Where the joint sits in the parent link's frame [m].
    pub origin_m: [f64; 3],
    /// Its axis in the parent link's frame [1] (normalised).
    pub axis: [f64; 3],
    /// Its range [deg]; past it the joint stop pushes back.
    pub min_deg: f64,
    /// See `min_deg` [deg].
    pub max_deg: f64,
    /// Viscous damping [N m s].
    #[serde(default)]
    pub viscous_nms: f64,
    /// Mass of the link it turns [kg].
    pub mass_kg: f64,
    /// The link's centre of mass in its frame [m].
    #[serde(default)]
    pub com_m: [f64; 3],
    /// The link's principal inertias about its centre of mass [kg m^2].
    #[serde(default)]
    pub inertia_kgm2: [f64; 3],
    /// Inertia on the joint itself [kg m^2].
    #[serde(default)]
    pub armature_kgm2: f64,
}

/// One muscle, as a profile writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleTable {
    /// The muscle's name (its JointState entry on `muscle_states`).
    pub name: String,
    /// Path length at the rest posture `q = 0` [m].
    pub l0_m: f64,
    /// Signed moment arm at each joint it spans, by joint name [m]; the
    /// joints it does not name it does not span.
    pub moment_arm_m: BTreeMap<String, f64>,
    /// Friction lever at each joint it spans [m]; by default the moment
    /// arm's magnitude.
    #[serde(default)]
    pub friction_lever_m: BTreeMap<String, f64>,
}

/// The body part of a simulator's table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyTable {
    /// Joints, base first.
    pub joints: Vec<JointTable>,
    /// Muscles.
    pub muscles: Vec<MuscleTable>,
    /// Linear stiffness K1 of every muscle [N/m].
    pub k1_n_per_m: f64,
    /// Quadratic stiffness K2 [N/m^2].
    pub k2_n_per_m2: f64,
    /// Muscle friction coefficient MU [1].
    pub muscle_friction: f64,
    /// Friction smoothing velocity [rad/s].
    pub friction_smoothing_rad_per_s: f64,
    /// Gravity, pointing down the base frame's z [m/s^2].
    pub gravity_m_per_s2: f64,
    /// Stiffness of the joint stops [N m/rad].
    pub stop_stiffness_nm_per_rad: f64,
    /// Damping inside a joint stop [N m s].
    pub stop_damping_nms: f64,
    /// Physics substep [s].
    pub dt_s: f64,
}

impl BodyTable {
    /// The checked body. `ck` names fields under the simulator's table.
    pub fn to_params(&self, ck: &FieldChecker<'_>) -> Result<BodyParams, ProfileError> {
        for (name, v) in [
            ("k1_n_per_m", self.k1_n_per_m),
            (
                "friction_smoothing_rad_per_s",
                self.friction_smoothing_rad_per_s,
            ),
            ("dt_s", self.dt_s),
        ] {
            ck.positive(name, v)?;
        }
        for (name, v) in [
            ("k2_n_per_m2", self.k2_n_per_m2),
            ("muscle_friction", self.muscle_friction),
            ("gravity_m_per_s2", self.gravity_m_per_s2),
            ("stop_stiffness_nm_per_rad", self.stop_stiffness_nm_per_rad),
            ("stop_damping_nms", self.stop_damping_nms),
        ] {
            ck.non_negative(name, v)?;
        }
        if self.joints.is_empty() {
            return Err(ck.err("joints", "expected at least one joint"));
        }
        let mut links = Vec::with_capacity(self.joints.len());
        let mut limits = Vec::with_capacity(self.joints.len());
        let mut viscous = Vec::with_capacity(self.joints.len());
        for (j, joint) in self.joints.iter().enumerate() {
            let at = |f: &str| format!("joints[{j}].{f}");
            if self.joints[..j].iter().any(|o| o.name == joint.name) {
                return Err(ck.err(at("name"), format!("`{}` is named twice", joint.name)));
            }
            for (k, v) in joint.origin_m.iter().chain(&joint.com_m).enumerate() {
                let field = if k < 3 { "origin_m" } else { "com_m" };
                ck.finite(&at(field), *v)?;
            }
            let norm = joint.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 1e-9) {
                return Err(ck.err(at("axis"), "expected a non-zero, finite direction"));
            }
            ck.finite(&at("min_deg"), joint.min_deg)?;
            ck.finite(&at("max_deg"), joint.max_deg)?;
            if joint.min_deg >= joint.max_deg {
                return Err(ck.err(
                    at("max_deg"),
                    format!("expected more than min_deg ({})", joint.min_deg),
                ));
            }
            ck.positive(&at("mass_kg"), joint.mass_kg)?;
            for v in joint.inertia_kgm2 {
                ck.non_negative(&at("inertia_kgm2"), v)?;
            }
            ck.non_negative(&at("armature_kgm2"), joint.armature_kgm2)?;
            ck.non_negative(&at("viscous_nms"), joint.viscous_nms)?;
            limits.push([joint.min_deg.to_radians(), joint.max_deg.to_radians()]);
            viscous.push(joint.viscous_nms);
            links.push(LinkSpec {
                name: joint.name.clone(),
                origin_m: joint.origin_m,
                axis: joint.axis,
                mass_kg: joint.mass_kg,
                com_m: joint.com_m,
                inertia_kgm2: joint.inertia_kgm2,
                armature_kgm2: joint.armature_kgm2,
            });
        }
        if self.muscles.is_empty() {
            return Err(ck.err("muscles", "expected at least one muscle"));
        }
        let index = |name: &str| self.joints.iter().position(|j| j.name == name);
        let n = self.joints.len();
        let mut muscles = Vec::with_capacity(self.muscles.len());
        for (i, m) in self.muscles.iter().enumerate() {
            let at = |f: &str| format!("muscles[{i}].{f}");
            if self.muscles[..i].iter().any(|o| o.name == m.name) {
                return Err(ck.err(at("name"), format!("`{}` is named twice", m.name)));
            }
            ck.positive(&at("l0_m"), m.l0_m)?;
            if m.moment_arm_m.is_empty() {
                return Err(ck.err(at("moment_arm_m"), "expected the joints it spans"));
            }
            let mut moment = vec![0.0; n];
            let mut lever = vec![0.0; n];
            for (joint, g) in &m.moment_arm_m {
                let field = at(&format!("moment_arm_m.{joint}"));
                let j = index(joint).ok_or_else(|| ck.err(&field, "expected a joint's name"))?;
                ck.finite(&field, *g)?;
                moment[j] = *g;
                lever[j] = g.abs();
            }
            for (joint, w) in &m.friction_lever_m {
                let field = at(&format!("friction_lever_m.{joint}"));
                let j = index(joint).ok_or_else(|| ck.err(&field, "expected a joint's name"))?;
                ck.non_negative(&field, *w)?;
                lever[j] = *w;
            }
            muscles.push(MuscleSpec {
                name: m.name.clone(),
                l0_m: m.l0_m,
                moment_arm_m: moment,
                friction_lever_m: lever,
            });
        }
        let params = BodyParams {
            chain: Chain::new(links, [0.0, 0.0, -self.gravity_m_per_s2]),
            muscles,
            k1_n_per_m: self.k1_n_per_m,
            k2_n_per_m2: self.k2_n_per_m2,
            muscle_friction: self.muscle_friction,
            friction_smoothing_rad_per_s: self.friction_smoothing_rad_per_s,
            joint_viscous_nms: viscous,
            joint_limits_rad: limits,
            stop_stiffness_nm_per_rad: self.stop_stiffness_nm_per_rad,
            stop_damping_nms: self.stop_damping_nms,
            dt_s: self.dt_s,
        };
        params.check().map_err(|e| ck.err("", e))?;
        Ok(params)
    }
}
