//! The six D4MORL MuJoCo tasks (cargo feature `mujoco`).
//!
//! Physics runs in the MuJoCo C library (3.17.0, through the `mujoco-rs` =7.0.0 bindings,
//! linked against `libmujoco.so.3.17.0` from the PyPI wheel `mujoco==3.17.0`; see
//! `scripts/setup.sh`). The models are diffmorl's own MJCF files in `assets/mujoco/`,
//! carrying the physical parameters of the PGMORL models that D4MORL used (not stock
//! Gym's); a parity test (`tests/mujoco.rs`) compiles each one next to the published
//! reference model and checks bit-identical trajectories.
//!
//! Every task follows the paper's App. B.1 (Table 5) and the PGMORL / PEDA environment code:
//!
//! | id | dt (timestep × skip) | observation | action range | objectives per step | terminates |
//! |---|---|---|---|---|---|
//! | `MO-HalfCheetah-v2` | 0.01 × 5 | qpos\[1:\] ‖ qvel (17) | ±1 (6) | run = min(4, Δx/dt) + 1; energy = 5 − Σa² | \|qpos\[2\]\| ≥ 50° |
//! | `MO-Hopper-v2` | 0.002 × 5 | qpos\[1:\] ‖ clip(qvel, ±10) (11) | ±2, ±2, ±4 | o = 1 − 2e-4·Σa²; run = 1.5·Δx/dt + o; jump = 12·(qpos\[1\] − 1.25) + o | unhealthy |
//! | `MO-Hopper-v3` | as Hopper | 11 | as Hopper | run = 1.5·Δx/dt + 1; jump = 12·(qpos\[1\] − 1.25) + 1; energy = 5 − Σa² | unhealthy |
//! | `MO-Walker2d-v2` | 0.002 × 4 | qpos\[1:\] ‖ clip(qvel, ±10) (17) | ±1 (6) | run = Δx/dt + 1; energy = 5 − Σa² | not (0.8 < qpos\[1\] < 2 and −1 < qpos\[2\] < 1) |
//! | `MO-Ant-v2` | 0.01 × 5 | qpos\[2:\] ‖ qvel (27) | ±1 (8) | o = 1 − 0.5·Σa²; x = Δx/dt + o; y = Δy/dt + o | state not finite |
//! | `MO-Swimmer-v2` | 0.01 × 4 | qpos\[2:\] ‖ qvel (8) | ±1 (2) | run = Δx/dt; energy = 0.3 − 0.15·Σa² | never |
//!
//! Hopper is healthy iff `state\[1\] > 0.4` and `|state\[2..6\]| < π/2` element-wise, with
//! `state = \[qpos, qvel\]`. `a` is the clipped action. Δx is the change of `qpos\[0\]` over
//! one environment step; for the Ant it is the torso body's position as Gym's
//! `get_body_com` reads it (`xpos`, which after `mj_step` still holds the kinematics of
//! the last substep's start — the one-substep lag D4MORL's numbers were recorded with).
//!
//! Reset: the model's initial state plus noise — U(±1e-3) on qpos and qvel for Hopper,
//! Walker2d and Swimmer (Hopper keeps its initial height), U(±1e-3) on qpos and
//! 1e-3·N(0, 1) on qvel for HalfCheetah and Ant — drawn from a generator seeded by the
//! reset seed ([`MujocoEnv::set_reset_noise`] changes the scale; 0 is PGMORL's
//! deterministic reset). Episodes are truncated at 500 steps. The hypervolume reference is the
//! origin, as in PEDA (every objective is non-negative for any sensible policy).
//!
//! One compiled model per task is shared (read-only) by every copy; each copy owns its
//! `MjData`, so [`crate::VecEnv`] steps many copies on all cores.

use std::sync::{Arc, OnceLock};

use diffmorl_core::seed::Rng;
use mujoco_rs::wrappers::mj_data::MjData;
use mujoco_rs::wrappers::mj_model::{MjModel, MjtObjBase};
use rand::{Rng as _, SeedableRng};
use rand_distr::StandardNormal;

use crate::{EnvEntry, EnvError, EnvSpec, MoEnv, Step, StepStatus};

/// Episode length of every D4MORL task.
pub const MAX_EPISODE_STEPS: usize = 500;

/// Half-width of the reset noise.
pub const RESET_NOISE: f64 = 1e-3;

/// Name of the custom numeric field through which a model file asks for its masses to be
/// rescaled to a total (what MuJoCo 3's deprecated `settotalmass` did).
pub const TOTAL_MASS_FIELD: &str = "diffmorl_total_mass";

/// One of the six D4MORL MuJoCo tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Task {
    /// `MO-HalfCheetah-v2`: run speed vs energy efficiency.
    HalfCheetah,
    /// `MO-Hopper-v2`: run speed vs jump height.
    Hopper,
    /// `MO-Hopper-v3`: run speed, jump height and energy efficiency.
    Hopper3,
    /// `MO-Walker2d-v2`: run speed vs energy efficiency.
    Walker2d,
    /// `MO-Ant-v2`: x speed vs y speed.
    Ant,
    /// `MO-Swimmer-v2`: run speed vs energy efficiency.
    Swimmer,
}

/// How the reset perturbs the model's initial velocities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum VelocityNoise {
    Uniform,
    Gaussian,
}

impl Task {
    /// All six, in the order the registry lists them.
    pub const ALL: [Task; 6] = [
        Task::HalfCheetah,
        Task::Hopper,
        Task::Hopper3,
        Task::Walker2d,
        Task::Ant,
        Task::Swimmer,
    ];

    /// Registry id.
    pub fn id(self) -> &'static str {
        match self {
            Task::HalfCheetah => "MO-HalfCheetah-v2",
            Task::Hopper => "MO-Hopper-v2",
            Task::Hopper3 => "MO-Hopper-v3",
            Task::Walker2d => "MO-Walker2d-v2",
            Task::Ant => "MO-Ant-v2",
            Task::Swimmer => "MO-Swimmer-v2",
        }
    }

    /// The task registered as `id`, if any.
    pub fn from_id(id: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.id() == id)
    }

    /// File name of the model in `assets/mujoco/` (both Hopper tasks share one).
    pub fn model_file(self) -> &'static str {
        match self {
            Task::HalfCheetah => "half_cheetah.xml",
            Task::Hopper | Task::Hopper3 => "hopper.xml",
            Task::Walker2d => "walker2d.xml",
            Task::Ant => "ant.xml",
            Task::Swimmer => "swimmer.xml",
        }
    }

    /// The MJCF text of diffmorl's model for this task (embedded in the binary).
    pub fn model_xml(self) -> &'static str {
        match self {
            Task::HalfCheetah => include_str!("../assets/mujoco/half_cheetah.xml"),
            Task::Hopper | Task::Hopper3 => include_str!("../assets/mujoco/hopper.xml"),
            Task::Walker2d => include_str!("../assets/mujoco/walker2d.xml"),
            Task::Ant => include_str!("../assets/mujoco/ant.xml"),
            Task::Swimmer => include_str!("../assets/mujoco/swimmer.xml"),
        }
    }

    /// Physics steps per environment step.
    pub fn frame_skip(self) -> usize {
        match self {
            Task::HalfCheetah | Task::Hopper | Task::Hopper3 | Task::Ant => 5,
            Task::Walker2d | Task::Swimmer => 4,
        }
    }

    /// Leading qpos entries left out of the observation (the unobservable position).
    fn qpos_skip(self) -> usize {
        match self {
            Task::HalfCheetah | Task::Hopper | Task::Hopper3 | Task::Walker2d => 1,
            Task::Ant | Task::Swimmer => 2,
        }
    }

    /// Velocities are clipped to ± this in the observation (Hopper, Walker2d).
    fn qvel_clip(self) -> Option<f64> {
        match self {
            Task::Hopper | Task::Hopper3 | Task::Walker2d => Some(10.0),
            _ => None,
        }
    }

    fn velocity_noise(self) -> VelocityNoise {
        match self {
            Task::HalfCheetah | Task::Ant => VelocityNoise::Gaussian,
            _ => VelocityNoise::Uniform,
        }
    }

    /// Objective names, in reward order (as in PGMORL / D4MORL).
    pub fn objective_names(self) -> &'static [&'static str] {
        match self {
            Task::HalfCheetah | Task::Walker2d | Task::Swimmer => {
                &["run_speed", "energy_efficiency"]
            }
            Task::Hopper => &["run_speed", "jump_height"],
            Task::Hopper3 => &["run_speed", "jump_height", "energy_efficiency"],
            Task::Ant => &["x_speed", "y_speed"],
        }
    }

    /// Upper action bound per dimension (the lower bound is its negative).
    fn action_high(self) -> Vec<f64> {
        match self {
            Task::Hopper | Task::Hopper3 => vec![2.0, 2.0, 4.0],
            Task::HalfCheetah | Task::Walker2d => vec![1.0; 6],
            Task::Ant => vec![1.0; 8],
            Task::Swimmer => vec![1.0; 2],
        }
    }

    /// The per-step objective vector from the position change, the applied action and the
    /// state after the step.
    fn objectives(self, vel: [f64; 2], action: &[f64], qpos: &[f64], out: &mut [f64]) {
        let sq: f64 = action.iter().map(|a| a * a).sum();
        match self {
            Task::HalfCheetah => {
                out[0] = vel[0].min(4.0) + 1.0;
                out[1] = 5.0 - sq;
            }
            Task::Hopper => {
                let other = 1.0 - 2e-4 * sq;
                out[0] = 1.5 * vel[0] + other;
                out[1] = 12.0 * (qpos[1] - HOPPER_INIT_HEIGHT) + other;
            }
            Task::Hopper3 => {
                out[0] = 1.5 * vel[0] + 1.0;
                out[1] = 12.0 * (qpos[1] - HOPPER_INIT_HEIGHT) + 1.0;
                out[2] = 5.0 - sq;
            }
            Task::Walker2d => {
                out[0] = vel[0] + 1.0;
                out[1] = 5.0 - sq;
            }
            Task::Ant => {
                let other = 1.0 - 0.5 * sq;
                out[0] = vel[0] + other;
                out[1] = vel[1] + other;
            }
            Task::Swimmer => {
                out[0] = vel[0];
                out[1] = 0.3 - 0.15 * sq;
            }
        }
    }

    /// The task's terminal test on the state after a step.
    fn terminated(self, qpos: &[f64], qvel: &[f64]) -> bool {
        match self {
            Task::HalfCheetah => qpos[2].abs() >= 50f64.to_radians(),
            Task::Hopper | Task::Hopper3 => {
                // state = [qpos, qvel]; Hopper's nq = 6, so state[2..6] = qpos[2..6].
                let healthy = qpos[1] > 0.4
                    && qpos[2..6]
                        .iter()
                        .all(|a| a.abs() < std::f64::consts::FRAC_PI_2);
                !healthy
            }
            Task::Walker2d => {
                let (h, ang) = (qpos[1], qpos[2]);
                !(0.8 < h && h < 2.0 && -1.0 < ang && ang < 1.0)
            }
            Task::Ant => !qpos.iter().chain(qvel).all(|v| v.is_finite()),
            Task::Swimmer => false,
        }
    }

    /// The task's static description.
    pub fn spec(self) -> EnvSpec {
        let high = self.action_high();
        let n_obj = self.objective_names().len();
        EnvSpec {
            id: self.id().to_string(),
            obs_dim: self.obs_dim(),
            act_dim: high.len(),
            action_low: high.iter().map(|h| -h).collect(),
            action_high: high,
            n_objectives: n_obj,
            objective_names: self
                .objective_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            max_episode_steps: MAX_EPISODE_STEPS,
            hv_reference: vec![0.0; n_obj],
        }
    }

    fn obs_dim(self) -> usize {
        match self {
            Task::HalfCheetah | Task::Walker2d => 17,
            Task::Hopper | Task::Hopper3 => 11,
            Task::Ant => 27,
            Task::Swimmer => 8,
        }
    }
}

/// The Hopper's initial torso height (`init_qpos[1]`), the zero of its jump objective.
const HOPPER_INIT_HEIGHT: f64 = 1.25;

/// Compiles an MJCF model and applies diffmorl's total-mass convention: if the model has
/// a custom numeric field [`TOTAL_MASS_FIELD`], its masses and inertias are rescaled to
/// that total with `mj_setTotalmass` followed by `mj_setConst`, which reproduces what
/// the deprecated compiler attribute `settotalmass` produces, bit for bit.
///
/// # Errors
/// MuJoCo's compiler message if the text does not compile.
pub fn compile_model(xml: &str) -> Result<MjModel, EnvError> {
    warnings_to_the_console_only();
    let mut model = MjModel::from_xml_string(xml)
        .map_err(|e| EnvError::InvalidConfig(format!("MuJoCo could not compile the model: {e}")))?;
    let total_mass = model
        .name_to_id(MjtObjBase::mjOBJ_NUMERIC, TOTAL_MASS_FIELD)
        .map(|id| model.numeric_data()[model.numeric_adr()[id] as usize]);
    if let Some(mass) = total_mass {
        model.set_totalmass(mass);
        let mut data = MjData::new(&mut model);
        data.set_const();
    }
    Ok(model)
}

/// MuJoCo's default log handler also appends every warning (an unstable simulation, say)
/// to `MUJOCO_LOG.TXT` in the working directory; a library leaves no files where its
/// caller runs, so warnings go to the console only. Set once, before the first model is
/// compiled (every MuJoCo object here comes from [`compile_model`]).
fn warnings_to_the_console_only() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        use mujoco_rs::wrappers::mj_logging::{log_config, set_log_config};
        let config = log_config().with_logto_file(false);
        // SAFETY: `Once` runs this on one thread, and no MuJoCo object exists yet: every
        // model is compiled after it returns.
        unsafe { set_log_config(config) }
    });
}

/// The compiled model of `task`, compiled once per process and shared.
pub fn shared_model(task: Task) -> Result<Arc<MjModel>, EnvError> {
    static MODELS: [OnceLock<Result<Arc<MjModel>, String>>; 6] = [
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
        OnceLock::new(),
    ];
    let slot = Task::ALL
        .iter()
        .position(|&t| t == task)
        .expect("task in ALL");
    MODELS[slot]
        .get_or_init(|| {
            compile_model(task.model_xml())
                .map(Arc::new)
                .map_err(|e| format!("{}: {} ({e})", task.id(), task.model_file()))
        })
        .clone()
        .map_err(EnvError::InvalidConfig)
}

/// One copy of a D4MORL MuJoCo task (see the module docs).
pub struct MujocoEnv {
    task: Task,
    spec: EnvSpec,
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    torso: usize,
    dt: f64,
    t: usize,
    action: Vec<f64>,
    reset_noise: f64,
}

impl std::fmt::Debug for MujocoEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoEnv")
            .field("task", &self.task)
            .field("t", &self.t)
            .finish()
    }
}

impl MujocoEnv {
    /// A copy of `task` on diffmorl's model for it.
    ///
    /// # Errors
    /// If the embedded model does not compile (a broken build).
    pub fn new(task: Task) -> Result<Self, EnvError> {
        Self::with_model(task, shared_model(task)?)
    }

    /// A copy of `task` on a caller-supplied compiled model (e.g. a reference model in a
    /// parity test). The model must have the task's joints and actuators.
    ///
    /// # Errors
    /// If the model's sizes do not fit the task's observation and action layout, or it has
    /// no body named `torso`.
    pub fn with_model(task: Task, model: Arc<MjModel>) -> Result<Self, EnvError> {
        let spec = task.spec();
        let (nq, nv, nu) = {
            let f = model.ffi();
            (f.nq as usize, f.nv as usize, f.nu as usize)
        };
        if nq - task.qpos_skip() + nv != spec.obs_dim || nu != spec.act_dim {
            return Err(EnvError::Mismatch(format!(
                "{}: model has nq {nq}, nv {nv}, nu {nu}; the task needs nq − {} + nv = {} and nu = {}",
                task.id(),
                task.qpos_skip(),
                spec.obs_dim,
                spec.act_dim
            )));
        }
        let torso = model
            .name_to_id(MjtObjBase::mjOBJ_BODY, "torso")
            .ok_or_else(|| {
                EnvError::Mismatch(format!("{}: model has no body 'torso'", task.id()))
            })?;
        let dt = model.opt().timestep * task.frame_skip() as f64;
        let init_qpos = model.qpos0().to_vec();
        let init_qvel = vec![0.0; nv];
        let data = MjData::new(model);
        Ok(Self {
            task,
            spec,
            data,
            init_qpos,
            init_qvel,
            torso,
            dt,
            t: 0,
            action: vec![0.0; nu],
            reset_noise: RESET_NOISE,
        })
    }

    /// Sets the reset-noise scale (default [`RESET_NOISE`], the D4MORL tasks'). Zero gives
    /// the deterministic reset of PGMORL's original environments, under which PGMORL
    /// recorded its policies' objectives.
    ///
    /// # Errors
    /// A negative or non-finite scale.
    pub fn set_reset_noise(&mut self, scale: f64) -> Result<(), EnvError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(EnvError::InvalidConfig(format!(
                "reset noise {scale} must be finite and ≥ 0"
            )));
        }
        self.reset_noise = scale;
        Ok(())
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Current generalised positions.
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// Current generalised velocities.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// The physics of one environment step and nothing else: clips `action` to the bounds,
    /// sets it as the control and advances `frame_skip` MuJoCo steps (no observation,
    /// objectives or step count; [`MoEnv::step_into`] adds those). Public so that
    /// benchmarks can time the physics alone.
    pub fn simulate(&mut self, action: &[f64]) {
        let mut a = std::mem::take(&mut self.action);
        self.spec.clip_action_into(action, &mut a);
        self.data.ctrl_mut().copy_from_slice(&a);
        for _ in 0..self.task.frame_skip() {
            self.data.step();
        }
        self.action = a;
    }

    /// Cartesian position of the `torso` body's frame (`xpos`), as Gym's `get_body_com`
    /// reads it: after a step it still holds the kinematics of the last substep's start.
    pub fn torso_xpos(&self) -> [f64; 3] {
        self.data.xpos()[self.torso]
    }

    /// The position whose change is the speed objective: `qpos[0]` (Ant: the torso's
    /// x and y as `xpos` holds them).
    fn position(&self) -> [f64; 2] {
        match self.task {
            Task::Ant => {
                let p = self.torso_xpos();
                [p[0], p[1]]
            }
            _ => [self.data.qpos()[0], 0.0],
        }
    }

    fn write_obs(&self, obs: &mut [f64]) {
        let qpos = &self.data.qpos()[self.task.qpos_skip()..];
        let (head, tail) = obs.split_at_mut(qpos.len());
        head.copy_from_slice(qpos);
        match self.task.qvel_clip() {
            Some(c) => {
                for (o, &v) in tail.iter_mut().zip(self.data.qvel()) {
                    *o = v.clamp(-c, c);
                }
            }
            None => tail.copy_from_slice(self.data.qvel()),
        }
    }
}

impl MoEnv for MujocoEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        crate::reset_with_buffers(self, seed)
    }

    fn reset_into(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = Rng::seed_from_u64(seed);
        self.data.reset();
        let c = self.reset_noise;
        let uniform = |rng: &mut Rng| {
            if c > 0.0 {
                rng.random_range(-c..c)
            } else {
                0.0
            }
        };
        // Noise is drawn for qpos first, then qvel, straight into MuJoCo's arrays.
        for (q, q0) in self.data.qpos_mut().iter_mut().zip(&self.init_qpos) {
            *q = q0 + uniform(&mut rng);
        }
        if matches!(self.task, Task::Hopper | Task::Hopper3) {
            self.data.qpos_mut()[1] = self.init_qpos[1];
        }
        let gaussian = self.task.velocity_noise() == VelocityNoise::Gaussian;
        for (v, v0) in self.data.qvel_mut().iter_mut().zip(&self.init_qvel) {
            *v = if gaussian {
                v0 + c * rng.sample::<f64, _>(StandardNormal)
            } else {
                v0 + uniform(&mut rng)
            };
        }
        self.data.forward();
        self.t = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f64]) -> Step {
        crate::step_with_buffers(self, action)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut [f64], reward: &mut [f64]) -> StepStatus {
        let before = self.position();
        self.simulate(action);
        let after = self.position();
        let vel = [
            (after[0] - before[0]) / self.dt,
            (after[1] - before[1]) / self.dt,
        ];
        self.task
            .objectives(vel, &self.action, self.data.qpos(), reward);
        self.t += 1;
        self.write_obs(obs);
        StepStatus {
            terminated: self.task.terminated(self.data.qpos(), self.data.qvel()),
            truncated: self.t >= self.spec.max_episode_steps,
        }
    }
}

/// Registry entries of the six tasks (behaviour policies: PGMORL's, loaded by the data
/// crate from a policy file, so `behaviour` is `None`).
pub(crate) fn entries() -> Vec<EnvEntry> {
    fn entry(id: &'static str, make: crate::MakeEnvFn) -> EnvEntry {
        EnvEntry {
            id,
            make,
            behaviour: None,
        }
    }
    vec![
        entry("MO-HalfCheetah-v2", || {
            Ok(Box::new(MujocoEnv::new(Task::HalfCheetah)?))
        }),
        entry("MO-Hopper-v2", || {
            Ok(Box::new(MujocoEnv::new(Task::Hopper)?))
        }),
        entry("MO-Hopper-v3", || {
            Ok(Box::new(MujocoEnv::new(Task::Hopper3)?))
        }),
        entry("MO-Walker2d-v2", || {
            Ok(Box::new(MujocoEnv::new(Task::Walker2d)?))
        }),
        entry("MO-Ant-v2", || Ok(Box::new(MujocoEnv::new(Task::Ant)?))),
        entry("MO-Swimmer-v2", || {
            Ok(Box::new(MujocoEnv::new(Task::Swimmer)?))
        }),
    ]
}
