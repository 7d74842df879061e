//! MODT(P): the Decision Transformer baseline (work in progress).
