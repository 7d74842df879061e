//! The trained CQL(P) actor as an [`Agent`].

use std::path::Path;

use diffmorl_data::normaliser::Normaliser;
use diffmorl_eval::{Agent, AgentError};
use diffmorl_nets::Mlp;
use diffmorl_train::checkpoint::Checkpoint;
use tch::{nn, Device, Tensor};

use super::network::{actor_net, mean_log_std};
use super::{CqlMeta, ALGO};
use crate::MethodError;

/// A trained CQL(P) actor acting deterministically (a = tanh(mean)) for a batch of
/// preferences.
pub struct CqlPolicy {
    _vs: nn::VarStore,
    actor: Mlp,
    meta: CqlMeta,
    norm: Normaliser,
    device: Device,
    prefs: Vec<Vec<f64>>,
}

impl CqlPolicy {
    /// Loads the actor of a run directory (or checkpoint file).
    pub fn load(run: &Path, device: Device) -> Result<Self, MethodError> {
        let ckpt: Checkpoint<CqlMeta> = diffmorl_train::load_run(run, &[ALGO], "CQL(P) ('cql')")?;
        let mut vs = nn::VarStore::new(device);
        let actor = actor_net(&ckpt.meta, &vs.root() / "actor")?;
        ckpt.load_into("model", &mut vs)?;
        Ok(Self {
            _vs: vs,
            actor,
            norm: ckpt.meta.data.normaliser.clone(),
            meta: ckpt.meta,
            device,
            prefs: Vec::new(),
        })
    }

    /// The run's metadata.
    pub fn meta(&self) -> &CqlMeta {
        &self.meta
    }
}

impl Agent for CqlPolicy {
    fn reset(&mut self, prefs: &[Vec<f64>], _seed: u64) -> Result<(), AgentError> {
        let n = self.meta.data.n_objectives;
        if let Some(p) = prefs.iter().find(|p| p.len() != n) {
            return Err(format!(
                "a preference has {} entries; this CQL(P) run has {n} objectives",
                p.len()
            )
            .into());
        }
        self.prefs = prefs.to_vec();
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let (o, n, u) = (
            self.meta.data.obs_dim,
            self.meta.data.n_objectives,
            self.meta.data.act_dim,
        );
        let b = active.len();
        if obs.len() != b * o {
            return Err(format!(
                "{} observation values for {b} environments of {o} dimensions",
                obs.len()
            )
            .into());
        }
        let d = o + n;
        let mut input = vec![0f32; b * d];
        for (k, &i) in active.iter().enumerate() {
            let pref = self.prefs.get(i).ok_or_else(|| {
                format!(
                    "environment {i} has no preference (reset with {} preferences)",
                    self.prefs.len()
                )
            })?;
            let row = &mut input[k * d..(k + 1) * d];
            self.norm
                .normalise_obs_into(&obs[k * o..(k + 1) * o], &mut row[..o]);
            for (dst, &w) in row[o..].iter_mut().zip(pref) {
                *dst = w as f32;
            }
        }
        let x = Tensor::from_slice(&input)
            .view([b as i64, d as i64])
            .to_device(self.device);
        let a = tch::no_grad(|| mean_log_std(&self.actor, &x, u as i64).0.tanh())
            .to_device(Device::Cpu)
            .contiguous()
            .view(-1);
        let a: Vec<f32> = Vec::<f32>::try_from(&a)?;
        Ok(a.chunks_exact(u)
            .flat_map(|r| self.norm.denormalise_action(r))
            .collect())
    }
}
