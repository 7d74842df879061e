//! What evaluation needs from a policy: actions for a batch of environments.

/// Error type agents return (any error, boxed).
pub type AgentError = Box<dyn std::error::Error + Send + Sync>;

/// A preference-conditioned policy acting for many environments at once, one
/// preference each. Batched on purpose: the DiffMORL planner denoises all
/// preferences' plans in one network call per diffusion step.
pub trait Agent {
    /// Starts a batch of episodes; environment `i` is conditioned on `prefs[i]`.
    /// `seed` seeds any randomness of the agent for this batch.
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError>;

    /// Actions (`active.len() × act_dim`, row-major) for the environments `active`
    /// (indices into the batch, ascending) whose current observations are `obs`
    /// (`active.len() × obs_dim`).
    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError>;

    /// Reward vectors (`active.len() × n_objectives`) that the last actions earned, for
    /// agents that track returns-to-go (Decision Transformer). Default: ignored.
    fn observe(&mut self, active: &[usize], rewards: &[f64]) {
        let _ = (active, rewards);
    }

    /// For planners: the next observations (`active.len() × obs_dim`, in the
    /// environment's units) that the plans of the last [`Self::act`] expected its actions
    /// to reach, so that diagnostics can tell a wrong plan from a plan its actions do not
    /// carry out. Default: `None` (the agent makes no plan).
    fn planned_next_observations(&self) -> Option<Vec<f64>> {
        None
    }
}

/// Any single-environment [`diffmorl_envs::Policy`] as a batched agent (used for the
/// analytic optimal policies and behaviour policies), noise-free unless the policy adds it.
pub struct PolicyAgent<P> {
    policy: P,
    prefs: Vec<Vec<f64>>,
    steps: Vec<usize>,
    rngs: Vec<diffmorl_core::seed::Rng>,
}

impl<P: diffmorl_envs::Policy> PolicyAgent<P> {
    /// Wraps `policy`.
    pub fn new(policy: P) -> Self {
        Self {
            policy,
            prefs: Vec::new(),
            steps: Vec::new(),
            rngs: Vec::new(),
        }
    }
}

impl<P: diffmorl_envs::Policy> Agent for PolicyAgent<P> {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError> {
        let stream = diffmorl_core::SeedStream::new(seed, "policy-agent");
        self.prefs = prefs.to_vec();
        self.steps = vec![0; prefs.len()];
        self.rngs = (0..prefs.len()).map(|i| stream.rng(i as u64)).collect();
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let obs_dim = obs.len() / active.len().max(1);
        let mut out = Vec::new();
        for (k, &i) in active.iter().enumerate() {
            let a = self.policy.act(
                &obs[k * obs_dim..(k + 1) * obs_dim],
                &self.prefs[i],
                self.steps[i],
                &mut self.rngs[i],
            );
            self.steps[i] += 1;
            out.extend(a);
        }
        Ok(out)
    }
}
