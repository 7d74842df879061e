//! The trained MODT(P) as an evaluation agent.

use super::*;

/// A trained MODT(P) acting for a batch of preferences (see the module docs).
pub struct Modt {
    _vs: nn::VarStore,
    net: DecisionTransformer,
    meta: ModtMeta,
    norm: Normaliser,
    device: Device,
    eval_context: usize,
    /// Per objective 1/(R_max − ret_low): a raw reward on the return labels' scale.
    reward_scale: Vec<f64>,
    prefs: Vec<Vec<f64>>,
    /// Per environment: the unweighted return label of its next step,
    /// `1 − Σ_{k<t} r_k/(R_max − ret_low)`.
    label: Vec<Vec<f64>>,
    /// Per environment, one row per step seen: normalised state.
    states: Vec<Vec<f32>>,
    /// Per environment, one row per step seen: return label (unweighted; the network
    /// weights it by ω).
    returns: Vec<Vec<f32>>,
    /// Per environment, one row per step acted: normalised action.
    actions: Vec<Vec<f32>>,
}

impl Modt {
    /// Loads the policy of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, MethodError> {
        let ckpt: Checkpoint<ModtMeta> =
            diffmorl_train::load_run(run, &[ALGO], "MODT(P) ('modt')")?;
        let mut vs = nn::VarStore::new(device);
        let net = build(&ckpt.meta, &vs);
        ckpt.load_into("model", &mut vs)?;
        let norm = ckpt.meta.data.normaliser.clone();
        let reward_scale = norm
            .r_max
            .iter()
            .zip(&norm.ret_low)
            .map(|(h, l)| {
                // A constant objective normalises to 1 whatever it earns (as
                // `Normaliser::normalise_return` does), so its label never moves.
                if (h - l).abs() > 1e-12 {
                    1.0 / (h - l)
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Self {
            _vs: vs,
            net,
            eval_context: ckpt.meta.config.eval_context,
            meta: ckpt.meta,
            norm,
            device,
            reward_scale,
            prefs: Vec::new(),
            label: Vec::new(),
            states: Vec::new(),
            returns: Vec::new(),
            actions: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &ModtMeta {
        &self.meta
    }

    /// Steps of history the agent conditions on (default: the run's `eval_context`).
    pub fn eval_context(&self) -> usize {
        self.eval_context
    }

    /// Conditions on the last `steps` steps from now on (1 ≤ steps ≤ context_len; PEDA
    /// evaluates with 5).
    pub fn set_eval_context(&mut self, steps: usize) -> Result<(), MethodError> {
        let k = self.meta.config.context_len;
        if steps == 0 || steps > k {
            return Err(MethodError::Config(format!(
                "eval context {steps} must be in 1..={k} (the run's context_len)"
            )));
        }
        self.eval_context = steps;
        Ok(())
    }

    /// The return label of environment `i`'s next step (unweighted, normalised scale).
    pub fn return_label(&self, i: usize) -> &[f64] {
        &self.label[i]
    }

    /// Actions for `envs`, all with `len` steps of history (the current one included).
    fn act_group(&mut self, envs: &[usize], len: usize) -> Result<Vec<Vec<f32>>, AgentError> {
        let (o, u, n) = (
            self.meta.data.obs_dim,
            self.meta.data.act_dim,
            self.meta.data.n_objectives,
        );
        let l = len.min(self.eval_context);
        let first = len - l;
        let b = envs.len();
        let mut s = Vec::with_capacity(b * l * o);
        let mut a = Vec::with_capacity(b * l * u);
        let mut r = Vec::with_capacity(b * l * n);
        let mut w = Vec::with_capacity(b * n);
        let mut t = Vec::with_capacity(b * l);
        for &i in envs {
            s.extend_from_slice(&self.states[i][first * o..]);
            a.extend_from_slice(&self.actions[i][first * u..]);
            // The current step's action slot: zero until chosen.
            a.extend(std::iter::repeat_n(0f32, u));
            r.extend_from_slice(&self.returns[i][first * n..]);
            w.extend(self.prefs[i].iter().map(|&v| v as f32));
            t.extend((first..len).map(|k| k as f32));
        }
        let dev = self.device;
        let tensor = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape).to_device(dev);
        let (bl, ll) = (b as i64, l as i64);
        let pred = tch::no_grad(|| {
            self.net.forward(
                &tensor(&s, &[bl, ll, o as i64]),
                &tensor(&a, &[bl, ll, u as i64]),
                &tensor(&r, &[bl, ll, n as i64]),
                &tensor(&w, &[bl, n as i64]),
                &tensor(&t, &[bl, ll]),
                false,
            )
        });
        let last = pred
            .select(1, ll - 1)
            .to_device(Device::Cpu)
            .contiguous()
            .view(-1);
        let flat = Vec::<f32>::try_from(&last)?;
        Ok(flat.chunks_exact(u).map(|c| c.to_vec()).collect())
    }
}

impl Agent for Modt {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some((i, p)) = prefs.iter().enumerate().find(|(_, p)| p.len() != n) {
            return Err(format!(
                "preference {i} has {} entries; the run has {n} objectives",
                p.len()
            )
            .into());
        }
        self.prefs = prefs.to_vec();
        self.label = vec![vec![1.0; n]; prefs.len()];
        self.states = vec![Vec::new(); prefs.len()];
        self.returns = vec![Vec::new(); prefs.len()];
        self.actions = vec![Vec::new(); prefs.len()];
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, u) = (self.meta.data.obs_dim, self.meta.data.act_dim);
        if obs.len() != active.len() * o {
            return Err(format!(
                "{} observation values for {} environments × {o}",
                obs.len(),
                active.len()
            )
            .into());
        }
        if let Some(&i) = active.iter().find(|&&i| i >= self.prefs.len()) {
            return Err(format!(
                "environment {i} is not in the batch of {} (call reset first)",
                self.prefs.len()
            )
            .into());
        }
        let mut row = vec![0f32; o];
        for (k, &i) in active.iter().enumerate() {
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row);
            self.states[i].extend_from_slice(&row);
            let label: Vec<f32> = self.label[i].iter().map(|&v| v as f32).collect();
            self.returns[i].extend_from_slice(&label);
        }
        // Group by history length (one group when all environments started together).
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (k, &i) in active.iter().enumerate() {
            let len = self.states[i].len() / o;
            match groups.iter_mut().find(|g| g.0 == len) {
                Some(g) => g.1.push(k),
                None => groups.push((len, vec![k])),
            }
        }
        let mut out = vec![0f64; active.len() * u];
        for (len, members) in groups {
            let envs: Vec<usize> = members.iter().map(|&k| active[k]).collect();
            let chosen = self.act_group(&envs, len)?;
            for (&k, a) in members.iter().zip(chosen) {
                out[k * u..(k + 1) * u].copy_from_slice(&self.norm.denormalise_action(&a));
                self.actions[active[k]].extend_from_slice(&a);
            }
        }
        Ok(out)
    }

    fn observe(&mut self, active: &[usize], rewards: &[f64]) {
        let n = self.meta.data.n_objectives;
        for (k, &i) in active.iter().enumerate() {
            if i >= self.label.len() || rewards.len() < (k + 1) * n {
                continue;
            }
            for j in 0..n {
                self.label[i][j] -= rewards[k * n + j] * self.reward_scale[j];
            }
        }
    }
}

/// Trains MODT(P) in a temporary run directory and returns the policy: for experiments
/// that need a policy but no files.
pub fn train_in_memory(
    cfg: &ModtConfig,
    dataset: &Dataset,
    device: Device,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Modt, MethodError> {
    diffmorl_train::in_temporary_run(
        ALGO,
        |run| {
            let mut report = |p: &TrainProgress| progress(p.step, p.loss);
            let request = TrainRequest::new(cfg, dataset, run)
                .named("in-memory")
                .device(device);
            train(&request, &mut report).map(drop)
        },
        |run| Modt::load(run, device),
    )
}
