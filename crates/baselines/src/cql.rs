//! CQL(P): conservative Q-learning with the preference as input (work in progress).
