//! MODT(P), the multi-objective Decision Transformer of PEDA (`diffmorl_baselines::modt`).

use diffmorl_baselines::modt::{self as method, ModtConfig};
use diffmorl_baselines::BaselineError;

use super::standard::StandardMethod;

/// MODT(P) (`--algo modt`).
pub static MODT: StandardMethod<ModtConfig, BaselineError> = StandardMethod {
    name: "modt",
    label: "MODT(P)",
    train: method::train,
    load: |run, device| {
        let p = method::Modt::load(run, device)?;
        let data = p.meta().data.clone();
        Ok((Box::new(p), data))
    },
};
