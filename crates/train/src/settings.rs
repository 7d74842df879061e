//! The settings every method's configuration shares, declared and checked once:
//! [`TrainSettings`] (the schedule, `train` in a configuration) and [`DataSettings`] (how
//! the training data is augmented and scaled, `data`). Each method nests both in its own
//! configuration (`cfg.train.steps`, `cfg.data.augmentation`); written flat, as
//! configurations were before (`train_steps`, `augmentation`), they still read
//! ([`diffmorl_core::config::NESTED_KEYS`]).

use diffmorl_core::config::ConfigError;
use diffmorl_data::mixup::Augmentation;
use diffmorl_data::normaliser::StateScaling;
use serde::{Deserialize, Serialize};

use crate::Schedule;

/// How long a run trains, on what batches, and how often it logs and checkpoints
/// (`train` in every method's configuration: `--set train.steps=8000`, or the alias
/// `train_steps=8000`).
///
/// The table has no serde defaults of its own: each method's configuration gives its own
/// (a missing `train` is the method's), and a config file that sets part of the table is
/// read over the method's values ([`RunConfig::from_file`](diffmorl_core::config::RunConfig::from_file)).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// Training steps N.
    pub steps: usize,
    /// Rows per batch before augmentation (b).
    pub batch_size: usize,
    /// Log the mean loss every this many steps.
    pub log_every: usize,
    /// Checkpoint every this many steps (and after the last).
    pub checkpoint_every: usize,
    /// The master seed of the run: every random choice of training flows from it.
    pub seed: u64,
}

impl Default for TrainSettings {
    /// 5 000 steps of 64, logged every 100, checkpointed every 1 000, seed 0 (each method's
    /// presets set their own).
    fn default() -> Self {
        Self {
            steps: 5_000,
            batch_size: 64,
            log_every: 100,
            checkpoint_every: 1_000,
            seed: 0,
        }
    }
}

impl TrainSettings {
    /// Checks what serde cannot: a batch, a log interval and a checkpoint interval of at
    /// least 1 (0 steps is a run that only writes its untrained weights). The error names
    /// the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (key, value) in [
            ("train.batch_size", self.batch_size),
            ("train.log_every", self.log_every),
            ("train.checkpoint_every", self.checkpoint_every),
        ] {
            if value == 0 {
                return Err(ConfigError::BadValue {
                    key: key.to_string(),
                    message: format!("{key} = 0: expected at least 1"),
                });
            }
        }
        Ok(())
    }

    /// The schedule of a new run of these settings (from step 0; [`crate::restore`] moves
    /// the start of a resumed one).
    pub fn schedule(&self) -> Schedule {
        Schedule::new(self.steps, self.log_every, self.checkpoint_every)
    }
}

/// How the training data is augmented and its states scaled (`data` in every method's
/// configuration: `--set data.augmentation.kind=mixup`, or the alias
/// `augmentation.kind=mixup`).
///
/// No serde defaults of its own, as [`TrainSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSettings {
    /// Augmentation of batches: none (CT, the default), mixup (MT) or noise.
    pub augmentation: Augmentation,
    /// State normalisation.
    pub state_scaling: StateScaling,
}

impl DataSettings {
    /// Checks what serde cannot (mixup's λ0 range); the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.augmentation
            .validate()
            .map_err(|message| ConfigError::BadValue {
                key: "data.augmentation.lambda0".into(),
                message,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_interval_or_batch_is_refused_by_its_key() {
        for (key, bad) in [
            (
                "train.batch_size",
                TrainSettings {
                    batch_size: 0,
                    ..Default::default()
                },
            ),
            (
                "train.log_every",
                TrainSettings {
                    log_every: 0,
                    ..Default::default()
                },
            ),
            (
                "train.checkpoint_every",
                TrainSettings {
                    checkpoint_every: 0,
                    ..Default::default()
                },
            ),
        ] {
            let e = bad.validate().unwrap_err();
            assert_eq!(e.key(), Some(key), "{e}");
            assert!(e.to_string().starts_with(key), "{e}");
        }
        assert!(TrainSettings::default().validate().is_ok());
        let s = TrainSettings {
            steps: 7,
            log_every: 2,
            checkpoint_every: 3,
            ..Default::default()
        }
        .schedule();
        assert_eq!(
            (s.start, s.total, s.log_every, s.checkpoint_every),
            (0, 7, 2, 3)
        );
    }

    #[test]
    fn a_bad_lambda0_is_refused_by_its_nested_key() {
        let d = DataSettings {
            augmentation: Augmentation::Mixup(diffmorl_data::mixup::MixupConfig {
                lambda0: -1.0,
                ..Default::default()
            }),
            ..Default::default()
        };
        assert_eq!(
            d.validate().unwrap_err().key(),
            Some("data.augmentation.lambda0")
        );
    }
}
