//! Few-step planning by distillation: a student planner learns to produce in `N` network
//! evaluations, without guidance, the plan its teacher makes with its guided many-step
//! sampler (8 DDIM steps with w = 1.2 by default, i.e. 16 row-evaluations per decision).
//! The paper's §C.1 names faster sampling as future work; this is trajectory distillation
//! in the manner of progressive distillation (Salimans & Ho 2022) with guidance folded in
//! (Meng et al. 2023), done in one stage from the teacher's own trajectories.
//!
//! Each step of distillation:
//!
//! 1. draws a batch of training fragments and keeps their first states s (the states a
//!    plan starts from); each row's preference ω is its fragment's, or, for a share
//!    [`Distillation::uniform_preferences`] of the rows, uniform on the simplex, because
//!    the evaluation asks for every preference, also where the data have none; the
//!    return condition is ω ⊙ (target · 1), as the planner asks at evaluation;
//! 2. runs the teacher's sampler exactly as it plans (x_K = temperature · z, s inpainted,
//!    guidance, clipping) and keeps x at every step: x_{τ_0} (= x_K), …, and the plan;
//! 3. for each of the student's `N` steps τ′_i (a subset of the teacher's steps, so that
//!    the student's i-th step starts where the teacher was at τ′_i), asks the student for
//!    x̂_0 at the teacher's x_{τ′_i} and regresses it onto the x̂_0* for which the student's
//!    deterministic DDIM step from x_{τ′_i} lands on the teacher's x_{τ′_{i+1}}:
//!    x_{τ′_{i+1}} = a_i x̂_0* + b_i x_{τ′_i}, so x̂_0* = (x_{τ′_{i+1}} − b_i x_{τ′_i}) / a_i;
//!    the last step's target is the teacher's plan itself;
//! 4. weights the squared error as training does (0 on the inpainted state, the
//!    configuration's `action_weight` on the executed first action), then Adam and the EMA.
//!
//! The student starts from the teacher's EMA weights, has the same network and data
//! description (normaliser, support, front), and is a DiffMORL run like any other: its
//! configuration records DDIM with `N` steps and guidance 1 (which the sampler runs on the
//! conditional rows alone), and [`crate::PlannerConfig::distilled`] names the teacher.
//! `diffmorl eval --run STUDENT` evaluates it; distilling a student again halves further.

use std::path::Path;

use diffmorl_core::seed::splitmix64;
use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind, SeedStream};
use diffmorl_data::fragments::{FragmentConfig, FragmentSampler};
use diffmorl_data::Dataset;
use diffmorl_diffusion::{
    Ema, GaussianDiffusion, NoiseRng, SampleOptions, Sampler, StepCoefficients,
};
use diffmorl_nets::Condition;
use tch::{nn::VarStore, Device, Kind, Tensor};

use crate::checkpoint::ALGO;
use crate::config::Distillation;
use crate::train::{
    batch_tensors, build_inverse_dynamics, build_model, descend, restore_with_average,
    PlannerNetwork,
};
use crate::{DiffmorlPlanner, MethodError, PlannerConfig};
use diffmorl_nets::optim::Adam;
use diffmorl_train::TrainSettings;
use diffmorl_train::{start_run, AdamRef, NoExtra, TrainStep, Weights};

pub use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
pub use diffmorl_train::TrainRequest;

/// What `diffmorl distill` asks for besides the teacher: the student's evaluations per
/// decision and its training.
#[derive(Debug, Clone, PartialEq)]
pub struct DistillSettings {
    /// Network evaluations per decision of the student (its DDIM steps); the teacher's
    /// steps must include the student's (1, 2, 4 or 8 of the default 8).
    pub evals: usize,
    /// Distillation steps.
    pub train_steps: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Fragments per batch.
    pub batch_size: usize,
    /// See [`Distillation::uniform_preferences`].
    pub uniform_preferences: f64,
    /// Master seed of the distillation.
    pub seed: u64,
}

impl Default for DistillSettings {
    fn default() -> Self {
        Self {
            evals: 1,
            train_steps: 2000,
            learning_rate: 3e-4,
            batch_size: 256,
            uniform_preferences: 0.5,
            seed: 0,
        }
    }
}

/// The student's configuration: the teacher's, with DDIM over `settings.evals` steps,
/// guidance 1, the distillation's training settings and [`PlannerConfig::distilled`]
/// naming the teacher (`teacher`, as given, at checkpoint step `teacher_step`).
pub fn student_config(
    teacher: &PlannerConfig,
    teacher_run: &Path,
    teacher_step: usize,
    settings: &DistillSettings,
) -> PlannerConfig {
    PlannerConfig {
        sampler: Sampler::ddim(settings.evals),
        guidance: 1.0,
        learning_rate: settings.learning_rate,
        train: TrainSettings {
            steps: settings.train_steps,
            batch_size: settings.batch_size,
            seed: settings.seed,
            ..teacher.train.clone()
        },
        distilled: Some(Distillation {
            teacher: teacher_run.display().to_string(),
            teacher_step,
            teacher_sampler: teacher.sampler,
            teacher_guidance: teacher.guidance,
            uniform_preferences: settings.uniform_preferences,
        }),
        ..teacher.clone()
    }
}

/// Distils the planner of `teacher_run` into a student trained as `request` asks (its
/// configuration from [`student_config`]; its dataset must be the teacher's). A new run
/// refuses a directory that holds a checkpoint; `request.resume` continues one.
pub fn distill(
    teacher_run: &Path,
    request: &TrainRequest<'_, PlannerConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let Some(distilled) = &cfg.distilled else {
        return Err(MethodError::Config(
            "distill: the student's configuration must name its teacher (`distilled`)".into(),
        ));
    };
    if !(0.0..=1.0).contains(&distilled.uniform_preferences) {
        return Err(MethodError::Config(format!(
            "distill: uniform_preferences = {} must lie in [0, 1]",
            distilled.uniform_preferences
        )));
    }
    let teacher_checkpoint = crate::checkpoint::load(teacher_run)?;
    let teacher = DiffmorlPlanner::from_checkpoint(&teacher_checkpoint, device)?;
    let tdata = &teacher.meta().data;
    if !tdata.dataset_fingerprint.matches(dataset) {
        return Err(MethodError::Config(format!(
            "distill: the dataset is not the one {} was trained on ({}); distil on the \
             teacher's training data",
            teacher_run.display(),
            tdata.dataset_name
        )));
    }
    let (previous, meta) = start_run(request, ALGO, |_, data| {
        // The teacher's description, so that the student normalises exactly as it does.
        *data = tdata.clone();
        Ok::<_, MethodError>(NoExtra {})
    })?;
    let mut learner = DistillStep::new(cfg, teacher, dataset, device)?;
    let l = &mut learner;
    // A new student starts from the teacher's average, a resumed one from its own.
    let schedule = restore_with_average(
        previous.as_ref(),
        Some(previous.as_ref().unwrap_or(&teacher_checkpoint)),
        request,
        (&mut l.vs, &mut l.ema, &mut l.adam),
    )?;
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// One distillation step's state (see the module docs).
struct DistillStep<'a> {
    cfg: &'a PlannerConfig,
    teacher: DiffmorlPlanner,
    sampler: FragmentSampler,
    student: PlannerNetwork,
    diffusion: GaussianDiffusion,
    /// The student's DDIM steps, noisiest first.
    coefficients: Vec<StepCoefficients>,
    /// For each of the student's steps, the index of the teacher's step it starts at.
    starts: Vec<usize>,
    /// Loss weights `[H, C]` (training's).
    weights: Tensor,
    n_objectives: usize,
    /// Uniform preferences on the whole simplex.
    simplex: PreferenceSampler,
    uniform_rows: usize,
    obs_dim: i64,
    vs: VarStore,
    adam: Adam,
    ema: Ema,
    stream: SeedStream,
    device: Device,
}

impl<'a> DistillStep<'a> {
    fn new(
        cfg: &'a PlannerConfig,
        teacher: DiffmorlPlanner,
        dataset: &Dataset,
        device: Device,
    ) -> Result<Self, MethodError> {
        let data = teacher.meta().data.clone();
        let sampler = FragmentSampler::new(
            dataset,
            &data.normaliser,
            FragmentConfig::new(cfg.horizon, cfg.return_label),
        )?;
        let vs = VarStore::new(device);
        let (student, diffusion) =
            build_model(cfg, data.obs_dim, data.act_dim, data.n_objectives, &vs)?;
        // Built so that the store holds the teacher's inverse-dynamics weights too (the
        // student executes its plans the same way); they are not trained.
        let _ = build_inverse_dynamics(cfg, data.obs_dim, data.act_dim, &vs);
        let student_opts = SampleOptions {
            sampler: cfg.sampler,
            guidance: None,
            temperature: teacher.sampling().temperature,
            ..SampleOptions::default()
        };
        let coefficients = diffusion.step_coefficients(&student_opts)?;
        let teacher_steps = teacher
            .diffusion
            .solver(teacher.sampling())?
            .steps()
            .to_vec();
        let starts = coefficients
            .iter()
            .map(|c| teacher_steps.iter().position(|&t| t == c.t))
            .collect::<Option<Vec<usize>>>()
            .ok_or_else(|| {
                MethodError::Config(format!(
                    "distill: the student's steps {:?} are not among the teacher's {:?}; \
                     choose a number of evaluations that divides the teacher's {}",
                    coefficients.iter().map(|c| c.t).collect::<Vec<_>>(),
                    teacher_steps,
                    teacher_steps.len()
                ))
            })?;
        let weights = diffusion.inpaint().loss_weights(
            cfg.horizon as i64,
            (data.obs_dim + data.act_dim) as i64,
            cfg.action_weight,
            device,
        );
        let trainable: Vec<(String, Tensor)> = diffmorl_nets::optim::trainable_by_name(&vs, &[])
            .into_iter()
            .filter(|(name, _)| !name.starts_with("invdyn"))
            .collect();
        let adam = Adam::new(trainable, cfg.learning_rate);
        let ema = Ema::new(&vs, cfg.ema.clone())?;
        let uniform = cfg
            .distilled
            .as_ref()
            .map_or(0.0, |d| d.uniform_preferences);
        Ok(Self {
            cfg,
            teacher,
            sampler,
            student,
            diffusion,
            coefficients,
            starts,
            weights,
            n_objectives: data.n_objectives,
            simplex: PreferenceSampler::new(
                SamplerKind::Uniform,
                PreferenceBounds::simplex(data.n_objectives),
            )
            .map_err(|e| MethodError::Config(e.to_string()))?,
            uniform_rows: (uniform * cfg.train.batch_size as f64).round() as usize,
            obs_dim: data.obs_dim as i64,
            vs,
            adam,
            ema,
            stream: SeedStream::new(cfg.train.seed, "distill"),
            device,
        })
    }
}

impl TrainStep for DistillStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let (cfg, k) = (self.cfg, self.n_objectives);
        let mut rng = self.stream.rng(step as u64);
        let batch = self.sampler.sample(cfg.train.batch_size, &mut rng);
        let b = batch.size;
        let mut preference = batch.preference.clone();
        for row in preference.chunks_exact_mut(k).take(self.uniform_rows) {
            // The whole simplex never rejects a draw.
            let w = self
                .simplex
                .sample(&mut rng)
                .map_err(|e| MethodError::Config(e.to_string()))?;
            for (dst, v) in row.iter_mut().zip(w) {
                *dst = v as f32;
            }
        }
        let (x, _mask, _) = batch_tensors(&batch, self.device);
        let state = x.select(1, 0).narrow(1, 0, self.obs_dim);
        let pref = Tensor::from_slice(&preference)
            .view([b as i64, k as i64])
            .to_device(self.device);
        let cond = Condition::new(pref.shallow_clone(), &pref * self.teacher.target_return());

        // The teacher's trajectory, exactly as it plans.
        let mut noise = NoiseRng::new(
            splitmix64(cfg.train.seed ^ splitmix64(step as u64)),
            self.device,
        );
        let opts = self.teacher.sampling().clone();
        let x_init = noise.normal(&x.size()) * opts.temperature;
        // x after the initial inpainting and after each of the teacher's steps.
        let mut trajectory: Vec<Tensor> = Vec::new();
        let plan = self.teacher.diffusion.sample_from(
            self.teacher.unet.as_ref(),
            &cond,
            &state,
            x_init,
            &opts,
            &mut noise,
            Some(&mut |x: &Tensor| trajectory.push(x.copy())),
        )?;

        let mut loss = Tensor::zeros([], (Kind::Float, self.device));
        let n = self.coefficients.len();
        for (i, c) in self.coefficients.iter().enumerate() {
            let x_t = &trajectory[self.starts[i]];
            let target = if c.last {
                plan.shallow_clone()
            } else {
                (&trajectory[self.starts[i + 1]] - x_t * c.next_from_xt) / c.next_from_x0
            };
            let t = Tensor::full([b as i64], c.t as i64, (Kind::Int64, self.device));
            let x0 = self
                .diffusion
                .predict_x0(self.student.as_ref(), x_t, &t, &cond);
            loss += ((x0 - target).square() * &self.weights).mean(Kind::Float);
        }
        let loss = loss / n as f64;
        descend(&loss, (&mut self.adam, &mut self.ema, &self.vs), step, None)
    }

    fn weights(&self) -> Weights<'_> {
        Weights::with_ema(&self.vs, self.ema.shadow(), AdamRef::Borrowed(&self.adam))
    }
}
