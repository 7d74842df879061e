//! MODULI: state-only diffusion planner with a DiT backbone (work in progress).
