//! Baselines trained on the same [`diffmorl_data::Dataset`] and evaluated through the same
//! [`diffmorl_eval::Agent`] interface as the DiffMORL planner.
//!
//! So far: [`bc::BehaviourCloning`], BC(P) of PEDA — an MLP on the normalised state and the
//! preference that regresses the action. The other baselines of SPEC §5 (MORvS(P), MODT(P),
//! CQL(P), MODULI) are a later milestone.
#![warn(missing_docs)]

pub mod bc;
