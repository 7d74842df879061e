//! Every method, each in its own file, listed once in [`REGISTRY`].
//!
//! To add a method: write its file here implementing [`crate::method::Method`] and add
//! one line to [`REGISTRY`] (the full checklist is in `ARCHITECTURE.md`).

use crate::method::Method;

mod cql;
mod diffmorl;
mod fns;
mod mlp_policy;
mod modt;
mod moduli;

/// Every method, in the order of the paper's tables (baselines, then DiffMORL), then the
/// sanity baselines; the report orders its columns by this list.
pub static REGISTRY: &[&dyn Method] = &[
    &modt::MODT,
    &mlp_policy::MORVS,
    &mlp_policy::BC,
    &cql::CQL,
    &moduli::MODULI,
    &diffmorl::DIFFMORL,
    &mlp_policy::BC_PLAIN,
];
