//! CQL(P), conservative Q-learning conditioned on the preference (`diffmorl_baselines::cql`).

use diffmorl_baselines::cql::{self as method, CqlConfig};
use diffmorl_baselines::BaselineError;

use super::standard::StandardMethod;

/// CQL(P) (`--algo cql`).
pub static CQL: StandardMethod<CqlConfig, BaselineError> = StandardMethod {
    name: "cql",
    label: "CQL(P)",
    train: method::train,
    load: |run, device| {
        let p = method::CqlPolicy::load(run, device)?;
        let data = p.meta().data.clone();
        Ok((Box::new(p), data))
    },
};
