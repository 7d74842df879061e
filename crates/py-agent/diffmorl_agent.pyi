"""Type stubs of `diffmorl_agent`, the libtorch-linking extension (crates/py-agent/src/lib.rs).

maturin ships this file, for a pure-Rust project, as `diffmorl_agent/__init__.pyi` in the wheel
together with an empty `py.typed` (maturin's project layout guide, "Adding Python type
information"). `python -m mypy.stubtest diffmorl_agent` (scripts/python-test.sh) checks it
against the built module. Use `diffmorl.load_agent` rather than this module directly.
"""

import os
from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import NDArray

__all__ = ["AgentError", "Agent", "load", "__doc__"]

class AgentError(ValueError):
    """An error of a diffmorl agent (bad run directory, shapes or call order), with the command line's message."""

@final
class Agent:
    """A trained run opened for acting (see `diffmorl.load_agent`); usable only on the thread that loaded it."""

    @property
    def env_id(self) -> str: ...
    @property
    def algo(self) -> str: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    @property
    def n_objectives(self) -> int: ...
    @property
    def sampling_json(self) -> str: ...
    def reset(self, preferences: NDArray[np.float64], seed: int = 0) -> None: ...
    def act(self, observations: NDArray[np.float64], active: Sequence[int] | None = None) -> NDArray[np.float64]: ...
    def observe(self, rewards: NDArray[np.float64], active: Sequence[int] | None = None) -> None: ...

def load(
    run_dir: str | os.PathLike[str],
    device: str = "cpu",
    sampler: str | None = None,
    steps: int | None = None,
    guidance: float | None = None,
    temperature: float | None = None,
    threads: int | None = None,
    support: str | None = None,
    return_target: str | None = None,
) -> Agent: ...
