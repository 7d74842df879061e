//! Exponential moving average of a model's weights, used for planning (decay 0.995, Decision
//! Diffuser's value), with Decision Diffuser's schedule.
//!
//! Decision Diffuser (`code/diffuser/utils/training.py`) calls `step_ema` every
//! `update_ema_every` = 10 optimizer steps; before `step_start_ema` = 2000 it copies the
//! live weights (so the average does not start from the random initialisation), after
//! that it blends `ema ← decay·ema + (1 − decay)·live`. [`Ema::step`] reproduces that
//! rule; set `start_step = 0` and `update_every = 1` for a plain per-step EMA.

use crate::error::{DiffusionError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use tch::{nn::VarStore, Tensor};

fn default_decay() -> f64 {
    0.995
}
fn default_start_step() -> usize {
    2000
}
fn default_update_every() -> usize {
    10
}

/// EMA schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmaConfig {
    /// Weight of the old average in each update (0.995).
    #[serde(default = "default_decay")]
    pub decay: f64,
    /// Before this step the average is reset to the live weights (DD: 2000).
    #[serde(default = "default_start_step")]
    pub start_step: usize,
    /// The average is touched only on steps divisible by this (DD: 10).
    #[serde(default = "default_update_every")]
    pub update_every: usize,
}

impl Default for EmaConfig {
    fn default() -> Self {
        Self {
            decay: default_decay(),
            start_step: default_start_step(),
            update_every: default_update_every(),
        }
    }
}

/// What [`Ema::step`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EmaAction {
    /// Not an update step.
    Skipped,
    /// Before `start_step`: the average was set to the live weights.
    Reset,
    /// The average was blended with the live weights.
    Updated,
}

/// Shadow copies of every variable of a `VarStore`, keyed by variable name.
#[derive(Debug)]
pub struct Ema {
    config: EmaConfig,
    shadow: BTreeMap<String, Tensor>,
}

impl Ema {
    /// An average initialised to the current weights of `vs`.
    pub fn new(vs: &VarStore, config: EmaConfig) -> Result<Self> {
        if !(0.0..=1.0).contains(&config.decay) || config.update_every == 0 {
            return Err(DiffusionError::InvalidConfig(format!(
                "EMA needs decay in [0, 1] and update_every >= 1, got {config:?}"
            )));
        }
        let _g = tch::no_grad_guard();
        let shadow = vs
            .variables()
            .into_iter()
            .map(|(k, v)| (k, v.detach().copy()))
            .collect();
        Ok(Self { config, shadow })
    }

    /// The schedule.
    pub fn config(&self) -> &EmaConfig {
        &self.config
    }

    /// The averaged tensors by variable name.
    pub fn shadow(&self) -> &BTreeMap<String, Tensor> {
        &self.shadow
    }

    /// Decision Diffuser's rule, to be called after optimizer step `step` (0-based
    /// count of the steps done before it, as DD's `self.step`): acts only when
    /// `step % update_every == 0`, resetting before `start_step` and blending after.
    // `usize::is_multiple_of` needs Rust 1.87; the workspace declares 1.85.
    #[allow(clippy::manual_is_multiple_of)]
    pub fn step(&mut self, step: usize, vs: &VarStore) -> Result<EmaAction> {
        if step % self.config.update_every != 0 {
            return Ok(EmaAction::Skipped);
        }
        if step < self.config.start_step {
            self.reset(vs)?;
            Ok(EmaAction::Reset)
        } else {
            self.update(vs)?;
            Ok(EmaAction::Updated)
        }
    }

    /// One blend ema ← decay·ema + (1 − decay)·live, whatever the schedule.
    pub fn update(&mut self, vs: &VarStore) -> Result<()> {
        let _g = tch::no_grad_guard();
        let live = vs.variables();
        let w = 1.0 - self.config.decay;
        for (name, sh) in self.shadow.iter_mut() {
            let v = Self::lookup(&live, name, sh)?;
            if v.is_floating_point() {
                // lerp_ is one fused in-place kernel: sh + w·(v − sh).
                let _ = sh.lerp_(&v.to_device(sh.device()), w);
            } else {
                sh.copy_(v);
            }
        }
        Ok(())
    }

    /// Sets the average to the live weights of `vs`.
    pub fn reset(&mut self, vs: &VarStore) -> Result<()> {
        let _g = tch::no_grad_guard();
        let live = vs.variables();
        for (name, sh) in self.shadow.iter_mut() {
            let v = Self::lookup(&live, name, sh)?;
            sh.copy_(v);
        }
        Ok(())
    }

    /// Copies the average into `target` (a second `VarStore` of the same network, used
    /// for planning). Every variable of `target` must have an average of equal shape.
    pub fn copy_to(&self, target: &mut VarStore) -> Result<()> {
        let _g = tch::no_grad_guard();
        for (name, mut v) in target.variables() {
            let sh = self
                .shadow
                .get(&name)
                .ok_or_else(|| DiffusionError::Variable(format!("no EMA weights for `{name}`")))?;
            if sh.size() != v.size() {
                return Err(DiffusionError::Variable(format!(
                    "`{name}`: EMA shape {:?} vs target {:?}",
                    sh.size(),
                    v.size()
                )));
            }
            v.copy_(sh);
        }
        Ok(())
    }

    /// Exchanges the averaged and the live weights of `vs` in place, so that the
    /// training network can plan with the EMA weights without a second copy of the
    /// model; calling it again restores both.
    pub fn swap(&mut self, vs: &mut VarStore) -> Result<()> {
        let _g = tch::no_grad_guard();
        let live = vs.variables();
        for (name, sh) in self.shadow.iter_mut() {
            let v = Self::lookup(&live, name, sh)?;
            let mut v = v.shallow_clone();
            let tmp = v.copy();
            v.copy_(sh);
            sh.copy_(&tmp);
        }
        Ok(())
    }

    fn lookup<'a>(
        live: &'a std::collections::HashMap<String, Tensor>,
        name: &str,
        sh: &Tensor,
    ) -> Result<&'a Tensor> {
        let v = live.get(name).ok_or_else(|| {
            DiffusionError::Variable(format!("`{name}` missing from the VarStore"))
        })?;
        if v.size() != sh.size() {
            return Err(DiffusionError::Variable(format!(
                "`{name}`: live shape {:?} vs EMA {:?}",
                v.size(),
                sh.size()
            )));
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{nn, Device, Kind};

    fn store() -> VarStore {
        let vs = VarStore::new(Device::Cpu);
        let _ = nn::linear(vs.root() / "l", 3, 2, Default::default());
        vs
    }

    fn set_all(vs: &VarStore, value: f64) {
        tch::no_grad(|| {
            for (_, mut v) in vs.variables() {
                let _ = v.fill_(value);
            }
        });
    }

    fn value(t: &Tensor) -> f64 {
        t.mean(Kind::Double).double_value(&[])
    }

    #[test]
    fn dd_schedule_and_blend() {
        let vs = store();
        set_all(&vs, 0.0);
        let cfg = EmaConfig {
            decay: 0.9,
            start_step: 4,
            update_every: 2,
        };
        let mut ema = Ema::new(&vs, cfg).unwrap();
        set_all(&vs, 1.0);
        assert_eq!(ema.step(1, &vs).unwrap(), EmaAction::Skipped);
        assert!(ema.shadow().values().all(|t| value(t) == 0.0));
        assert_eq!(ema.step(2, &vs).unwrap(), EmaAction::Reset);
        assert!(ema.shadow().values().all(|t| value(t) == 1.0));
        set_all(&vs, 2.0);
        assert_eq!(ema.step(3, &vs).unwrap(), EmaAction::Skipped);
        assert_eq!(ema.step(4, &vs).unwrap(), EmaAction::Updated);
        // 0.9·1 + 0.1·2
        assert!(ema.shadow().values().all(|t| (value(t) - 1.1).abs() < 1e-6));
        assert_eq!(ema.step(6, &vs).unwrap(), EmaAction::Updated);
        assert!(ema
            .shadow()
            .values()
            .all(|t| (value(t) - 1.19).abs() < 1e-6));
        // The live weights are untouched and still trainable.
        assert!(vs
            .variables()
            .values()
            .all(|t| value(t) == 2.0 && t.requires_grad()));
    }

    #[test]
    fn copy_to_planning_store_and_swap() {
        let train = store();
        set_all(&train, 3.0);
        let mut ema = Ema::new(
            &train,
            EmaConfig {
                decay: 0.5,
                start_step: 0,
                update_every: 1,
            },
        )
        .unwrap();
        set_all(&train, 5.0);
        ema.step(0, &train).unwrap();
        let mut plan = store();
        ema.copy_to(&mut plan).unwrap();
        assert!(plan
            .variables()
            .values()
            .all(|t| (value(t) - 4.0).abs() < 1e-6));
        let mut train = train;
        ema.swap(&mut train).unwrap();
        assert!(train
            .variables()
            .values()
            .all(|t| (value(t) - 4.0).abs() < 1e-6));
        assert!(ema.shadow().values().all(|t| value(t) == 5.0));
        ema.swap(&mut train).unwrap();
        assert!(train.variables().values().all(|t| value(t) == 5.0));
        // A store of another network is refused.
        let mut other = VarStore::new(Device::Cpu);
        let _ = nn::linear(other.root() / "l", 4, 2, Default::default());
        assert!(ema.copy_to(&mut other).is_err());
    }
}
