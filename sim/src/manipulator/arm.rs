//! The simulated arm: actuation (with mismatch and hysteresis) → rod chain → solved shape.

use super::hysteresis::Backlash;
use super::params::ArmParameters;
use crate::SimError;
use crate::rod::{
    Chain, CurvaturePiece, Element, RigidBody, Rod, Solution, Stiffness, WarmStart, Wrench, solve,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, Frames};
use ctwin_geometry::Pose;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// External load on the arm, beyond its own weight.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmLoad {
    /// A mass hanging at the tip (kg), loading along gravity.
    pub tip_mass: f64,
    /// A further wrench at the tip, in the true trocar frame (N, N m about the tip).
    pub tip_wrench: Wrench,
}

impl ArmLoad {
    /// A tip mass given in grams, as the paper's loads are.
    pub fn grams(grams: f64) -> Self {
        Self {
            tip_mass: grams * 1e-3,
            tip_wrench: Wrench::default(),
        }
    }
}

/// A finite load with a mass ≥ 0.
fn valid_load(load: &ArmLoad) -> bool {
    load.tip_mass.is_finite()
        && load.tip_mass >= 0.0
        && load
            .tip_wrench
            .force
            .iter()
            .chain(load.tip_wrench.moment.iter())
            .all(|v| v.is_finite())
}

/// What the actuation achieves after transmission gain, offsets and backlash.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Actuation {
    /// Stem rotation (rad).
    pub phi: f64,
    /// Feed (m).
    pub feed: f64,
    /// Bending vector `θ (cos δ, sin δ)` of segment 1 and 2 (rad).
    pub bending: [[f64; 2]; 2],
}

impl Actuation {
    /// The configuration this actuation would be in the constant-curvature model.
    pub fn as_configuration(&self) -> Configuration {
        let [b1, b2] = self.bending;
        Configuration::new(
            self.phi,
            self.feed,
            b1[0].hypot(b1[1]),
            b1[1].atan2(b1[0]),
            b2[0].hypot(b2[1]),
            b2[1].atan2(b2[0]),
        )
    }
}

/// The actuator chain's memory: one backlash channel per actuated degree of freedom.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActuatorState {
    phi: Backlash,
    feed: Backlash,
    bending: [[Backlash; 2]; 2],
}

impl ActuatorState {
    /// Fresh actuators of `params` (each backlash centred on its first input).
    pub fn new(params: &ArmParameters) -> Self {
        let b = &params.mismatch.backlash;
        Self {
            phi: Backlash::new(b.phi),
            feed: Backlash::new(b.feed),
            bending: [
                [Backlash::new(b.bending[0]); 2],
                [Backlash::new(b.bending[1]); 2],
            ],
        }
    }

    /// Feed the commanded configuration through gain, offset and backlash.
    pub fn update(&mut self, command: &Configuration, params: &ArmParameters) -> Actuation {
        let m = &params.mismatch;
        let mut bending = [[0.0; 2]; 2];
        let cmd = [
            (command.theta1(), command.delta1()),
            (command.theta2(), command.delta2()),
        ];
        for t in 0..2 {
            let theta = m.theta_gain[t] * cmd[t].0;
            let delta = cmd[t].1 + m.delta_offset[t];
            let (s, c) = delta.sin_cos();
            bending[t] = [
                self.bending[t][0].update(theta * c),
                self.bending[t][1].update(theta * s),
            ];
        }
        Actuation {
            phi: self.phi.update(command.phi()),
            feed: self.feed.update(command.feed()).max(0.0),
            bending,
        }
    }
}

/// The arm's state after a step: its true shape in the true trocar frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// The command of this step (rad, m).
    pub command: Configuration,
    /// What the actuation achieved.
    pub actuation: Actuation,
    /// Every frame of the arm, solved (true `tc`).
    pub frames: Frames,
    /// Centre line of the whole arm, base to tip (true `tc`).
    pub centerline: Vec<Pose>,
    /// The rod solution behind it (base wrench, iterations, residual).
    pub solution: Solution,
}

impl ArmState {
    /// The true tip pose `tc_T_tip`.
    pub fn tc_t_tip(&self) -> Pose {
        self.frames.tc_t_tip
    }
}

/// Indices of the frames among the chain's element ends.
struct Layout {
    /// Element whose end is `1b` (None: the base itself).
    b1: Option<usize>,
    e1: usize,
    b2: usize,
    e2: usize,
    tip: usize,
}

/// A quasi-statically simulated arm.
#[derive(Clone, Debug)]
pub struct ArmSim {
    params: ArmParameters,
    actuators: ActuatorState,
    warm: Option<WarmStart>,
    state: Option<ArmState>,
}

impl ArmSim {
    /// A simulator with the given parameters, not yet stepped.
    pub fn new(params: ArmParameters) -> Result<Self, SimError> {
        params.validate()?;
        Ok(Self {
            actuators: ActuatorState::new(&params),
            params,
            warm: None,
            state: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ArmParameters {
        &self.params
    }

    /// The last solved state.
    pub fn state(&self) -> Option<&ArmState> {
        self.state.as_ref()
    }

    /// One quasi-static step: the command at the end of the step is `command + rate · dt`
    /// (clamped to the joint limits), the actuators move (hysteresis), and the shape is solved
    /// warm-started from the previous step under the arm's weight and `load`.
    pub fn step(
        &mut self,
        command: &Configuration,
        rate: Option<&ConfigurationRate>,
        dt: f64,
        load: &ArmLoad,
    ) -> Result<&ArmState, SimError> {
        if !command.is_finite() || !dt.is_finite() || dt < 0.0 {
            return Err(SimError::InvalidInput(
                "command and time step must be finite, dt ≥ 0".into(),
            ));
        }
        let target = match rate {
            Some(r) if r.0.iter().all(|v| v.is_finite()) => {
                Configuration::from_vector(command.as_vector() + r.0 * dt)
            }
            Some(_) => {
                return Err(SimError::InvalidInput(
                    "configuration rate must be finite".into(),
                ));
            }
            None => *command,
        };
        let target = self.params.geometry.limits.clamp(&target);
        if !valid_load(load) {
            return Err(SimError::InvalidInput(
                "tip load must be finite, mass ≥ 0".into(),
            ));
        }
        // Advance the actuators on a copy: a failed solve leaves the state untouched.
        let mut actuators = self.actuators.clone();
        let actuation = actuators.update(&target, &self.params);
        let (state, warm) = self.solve_state(target, actuation, load, self.warm.as_ref())?;
        self.actuators = actuators;
        self.warm = Some(warm);
        self.state = Some(state);
        Ok(self.state.as_ref().expect("just set"))
    }

    /// The last step's actuation solved again under another `load`, the actuators where they
    /// are: a tip load that depends on the tip's pose (a grasp, a contact) is found by
    /// solving the same step for a sequence of loads until the two agree (see the twin's
    /// task coupling). Before any step there is nothing to solve again.
    pub fn resolve(&mut self, load: &ArmLoad) -> Result<&ArmState, SimError> {
        let Some(last) = self.state.as_ref() else {
            return Err(SimError::InvalidInput(
                "no step to solve again under a new load".into(),
            ));
        };
        if !valid_load(load) {
            return Err(SimError::InvalidInput(
                "tip load must be finite, mass ≥ 0".into(),
            ));
        }
        let (command, actuation) = (last.command, last.actuation);
        let (state, warm) = self.solve_state(command, actuation, load, self.warm.as_ref())?;
        self.warm = Some(warm);
        self.state = Some(state);
        Ok(self.state.as_ref().expect("just set"))
    }

    /// The solved shape of `actuation` (commanded as `command`) under `load`.
    fn solve_state(
        &self,
        command: Configuration,
        actuation: Actuation,
        load: &ArmLoad,
        warm: Option<&WarmStart>,
    ) -> Result<(ArmState, WarmStart), SimError> {
        let (chain, layout) = self.chain(&actuation, load)?;
        let (solution, warm) = solve(&chain, &self.params.solver, warm)?;
        let end = |i: Option<usize>| i.map_or(chain.base, |i| solution.element_ends[i]);
        let frames = Frames {
            tc_t_1b: end(layout.b1),
            tc_t_1e: end(Some(layout.e1)),
            tc_t_2b: end(Some(layout.b2)),
            tc_t_2e: end(Some(layout.e2)),
            tc_t_tip: end(Some(layout.tip)),
        };
        let mut centerline = vec![chain.base];
        for samples in &solution.samples {
            centerline.extend(samples.iter().skip(1));
        }
        Ok((
            ArmState {
                command,
                actuation,
                frames,
                centerline,
                solution,
            },
            warm,
        ))
    }

    /// The true `tc_T_tip` of one actuation under `load`, solved from `warm` (the solve's own
    /// warm start returned beside it), without touching the simulator's state. Identification
    /// evaluates a recorded run's shapes this way, only at the frames it compares, while
    /// [`ActuatorState`] replays the whole command history.
    pub fn tip_of(
        &self,
        actuation: &Actuation,
        load: &ArmLoad,
        warm: Option<&WarmStart>,
    ) -> Result<(Pose, WarmStart), SimError> {
        let (chain, layout) = self.chain(actuation, load)?;
        let (solution, warm) = solve(&chain, &self.params.solver, warm)?;
        Ok((solution.element_ends[layout.tip], warm))
    }

    /// The rod chain this simulator solves for an actuation and load (true trocar frame).
    pub fn chain_of(&self, actuation: &Actuation, load: &ArmLoad) -> Result<Chain, SimError> {
        self.chain(actuation, load).map(|(chain, _)| chain)
    }

    /// The rod chain of one actuation, in the true trocar frame, with the frame layout.
    fn chain(&self, a: &Actuation, load: &ArmLoad) -> Result<(Chain, Layout), SimError> {
        let p = &self.params;
        let g = &p.geometry;
        let gravity = p.gravity_in_tc();
        let mut elements = Vec::new();
        // Stem: an optional compliant stretch (at the trocar, or `pivot_behind` it, where the
        // chain then starts), then rigid to `1b`.
        let behind = p.mismatch.stem_compliance.map_or(0.0, |c| c.pivot_behind);
        let mut stem_left = a.feed + behind;
        if let Some(c) = p.mismatch.stem_compliance
            && stem_left > 0.0
        {
            let len = c.length.min(stem_left);
            let stiff = Stiffness {
                bending: [c.bending * len; 2],
                torsion: c.torsion * len,
                shear: 1e7,
                axial: 1e7,
            };
            elements.push(Element::Rod(Rod::straight(len, p.model, stiff)));
            stem_left -= len;
        }
        if stem_left > 0.0 {
            elements.push(Element::Rigid(RigidBody {
                offset: Pose::translation_z(stem_left),
                mass: 0.0,
                centre_of_mass: Vector3::zeros(),
            }));
        }
        let b1 = elements.len().checked_sub(1);
        let segment = |t: usize, length: f64, bend: [f64; 2]| -> Result<Rod, SimError> {
            let stiffness = Stiffness {
                bending: [p.bending_stiffness[t]; 2],
                torsion: p.torsional_stiffness[t],
                shear: p.shear_axial_stiffness[0],
                axial: p.shear_axial_stiffness[1],
            };
            let mut rod = Rod::straight(length, p.model, stiffness);
            rod.mass_per_length = p.segment_mass_per_length[t];
            // u* = (θ/L) (−sin δ, cos δ, 0) = (−b_y, b_x, 0) / L.
            let u = Vector3::new(-bend[1], bend[0], 0.0) / length;
            if u.norm() > 0.0 {
                rod.curvature.push(CurvaturePiece { until: length, u });
            }
            Ok(rod)
        };
        elements.push(Element::Rod(segment(0, g.segment1_length, a.bending[0])?));
        let e1 = elements.len() - 1;
        elements.push(Element::Rigid(RigidBody {
            offset: Pose::translation_z(g.rigid_link_length),
            mass: p.link_mass,
            centre_of_mass: Vector3::new(0.0, 0.0, 0.5 * g.rigid_link_length),
        }));
        let b2 = elements.len() - 1;
        elements.push(Element::Rod(segment(1, g.segment2_length, a.bending[1])?));
        let e2 = elements.len() - 1;
        elements.push(Element::Rigid(RigidBody {
            offset: Pose::translation_z(g.tip_offset),
            mass: p.wrist_mass,
            centre_of_mass: Vector3::new(0.0, 0.0, 0.5 * g.tip_offset),
        }));
        let tip = elements.len() - 1;
        let chain = Chain {
            base: Pose::rotation_z(a.phi) * Pose::translation_z(-behind),
            elements,
            gravity,
            tip_load: Wrench {
                force: load.tip_wrench.force + gravity * load.tip_mass,
                moment: load.tip_wrench.moment,
            },
        };
        Ok((
            chain,
            Layout {
                b1,
                e1,
                b2,
                e2,
                tip,
            },
        ))
    }
}
