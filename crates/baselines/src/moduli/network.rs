//! MODULI's networks in one `VarStore` (planner DiT, inverse dynamics, optional slider),
//! the checkpoint loading of their weights, and its diffusion process.

use super::*;

/// The networks of a run, all in one `VarStore` under `planner`, `invdyn`, `slider`.
pub(super) struct Nets {
    pub(super) planner: PlannerNet,
    pub(super) invdyn: InvDynamics,
    pub(super) slider: Option<SliderNet>,
}

pub(super) fn build(meta: &ModuliMeta, vs: &VarStore) -> Nets {
    let cfg = &meta.config;
    let (o, u, n) = (
        meta.data.obs_dim as i64,
        meta.data.act_dim as i64,
        meta.data.n_objectives as i64,
    );
    let base = DitConfig {
        x_dim: o,
        emb_dim: cfg.emb_dim as i64,
        d_model: cfg.d_model as i64,
        n_heads: cfg.n_heads as i64,
        depth: cfg.depth as i64,
    };
    diffmorl_nets::with_seeded_init(splitmix64(cfg.train.seed), || {
        let root = vs.root();
        Nets {
            planner: planner_net(&(&root / "planner"), base, n, cfg.cond_hidden as i64),
            invdyn: InvDynamics::new(&(&root / "invdyn"), o, u, cfg.invdyn_hidden as i64),
            slider: (cfg.slider.steps > 0).then(|| {
                let dit = DitConfig {
                    d_model: cfg.slider.d_model as i64,
                    n_heads: cfg.slider.n_heads as i64,
                    depth: cfg.slider.depth as i64,
                    ..base
                };
                SliderNet::new(&(&root / "slider"), dit, n)
            }),
        }
    })
}

pub(super) fn diffusion_of(
    meta: &ModuliMeta,
    device: Device,
) -> Result<GaussianDiffusion, MethodError> {
    let mut dcfg = DiffusionConfig::new(meta.data.obs_dim as i64, 0);
    dcfg.n_steps = meta.config.diffusion_steps;
    dcfg.cond_drop_prob = meta.config.cond_drop_prob;
    dcfg.prediction = Prediction::Sample;
    GaussianDiffusion::new(dcfg, device).map_err(|e| MethodError::Config(format!("diffusion: {e}")))
}

/// Copies every variable of `vs` from the checkpoint: the inverse dynamics from
/// `invdyn_prefix`, the rest from `prefix` (`ema` or `model`).
pub(super) fn load_store(
    ckpt: &Checkpoint<ModuliMeta>,
    vs: &mut VarStore,
    prefix: &str,
    invdyn_prefix: &str,
) -> Result<(), MethodError> {
    let _g = tch::no_grad_guard();
    let device = vs.device();
    for (name, mut var) in vs.variables() {
        let from = if name.starts_with("invdyn.") {
            invdyn_prefix
        } else {
            prefix
        };
        let t = ckpt.tensor(from, &name, device)?;
        if t.size() != var.size() {
            return Err(MethodError::Config(format!(
                "{}: '{from}.{name}' has shape {:?}, the network expects {:?}",
                ckpt.path.display(),
                t.size(),
                var.size()
            )));
        }
        var.copy_(&t);
    }
    Ok(())
}
