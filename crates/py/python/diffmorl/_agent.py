"""`diffmorl.load_agent`: trained agents, from the separate `diffmorl_agent` module that
links libtorch (so the rest of the package imports without it)."""

from __future__ import annotations

import importlib as _importlib
import os as _os
import threading as _threading
from collections.abc import Iterable
from types import ModuleType
from typing import TYPE_CHECKING, Any, Callable, TypeVar

import numpy as _np

from . import _args
from ._core import DiffmorlError

if TYPE_CHECKING:
    import diffmorl_agent
    from numpy.typing import ArrayLike, NDArray

    from ._args import Whole

_T = TypeVar("_T")

_TORCH_VERSION = "2.11"


def _import_agent_module() -> ModuleType:
    # torch first, where installed: its libtorch is then the one the agent module binds
    # to (one libtorch per process). It must be the version diffmorl was built on.
    # (importlib: only its version is read, and type checkers need not analyse torch.)
    try:
        torch: ModuleType | None = _importlib.import_module("torch")
    except ImportError:
        torch = None
    if torch is not None and not str(torch.__version__).startswith(_TORCH_VERSION):
        raise ImportError(
            f"diffmorl.load_agent needs torch {_TORCH_VERSION} (diffmorl's libtorch), "
            f"but torch {torch.__version__} is imported"
        )
    try:
        import diffmorl_agent
    except ImportError as e:
        raise ImportError(
            "diffmorl.load_agent needs the diffmorl-agent wheel (it links libtorch): "
            "./scripts/python-install.sh builds and installs it with diffmorl"
        ) from e
    return diffmorl_agent


def _rows(x: ArrayLike) -> NDArray[_np.float64]:
    return _np.ascontiguousarray(_np.atleast_2d(x), dtype=_np.float64)


class Agent:
    """A trained diffmorl agent (DiffMORL or a baseline) acting for a batch of
    environments, one preference each. Use `load_agent`.

        agent.reset(preferences, seed)        # starts a batch (n, n_objectives)
        actions = agent.act(observations)     # (n, obs_dim) -> (n, act_dim)
        agent.observe(rewards)                # for MODT(P) / MORvS(P) returns-to-go

    `act(observations, preferences)` starts a batch by itself when the preferences differ
    from the current batch's. `active` (ascending indices) acts for a subset, e.g. the
    environments still running.
    """

    env_id: str
    algo: str
    obs_dim: int
    act_dim: int
    n_objectives: int

    def __init__(self, inner: diffmorl_agent.Agent, module: ModuleType) -> None:
        # The Rust agent may be used only on the thread that made it (pyo3 would raise a
        # PanicException elsewhere): checked here, as a DiffmorlError.
        self._thread = _threading.get_ident()
        self._inner = inner
        self._error: type[Exception] = module.AgentError
        self._prefs: NDArray[_np.float64] | None = None
        self._seed = 0
        self.env_id = inner.env_id
        self.algo = inner.algo
        self.obs_dim = inner.obs_dim
        self.act_dim = inner.act_dim
        self.n_objectives = inner.n_objectives

    def _check_thread(self) -> None:
        if _threading.get_ident() != self._thread:
            raise DiffmorlError(
                "this agent was loaded on another thread and can act only there; "
                "load one agent per thread (diffmorl.load_agent)"
            )

    def _call(self, f: Callable[..., _T], *args: Any) -> _T:
        self._check_thread()
        try:
            return f(*args)
        except self._error as e:
            raise DiffmorlError(str(e)) from None

    def reset(self, preferences: ArrayLike, seed: Whole = 0) -> None:
        """Starts a batch: environment i is conditioned on `preferences[i]`."""
        p = _rows(preferences)
        s = _args.seed(seed)
        self._call(self._inner.reset, p, s)
        self._prefs = p.copy()
        self._seed = s

    def act(
        self, observations: ArrayLike, preferences: ArrayLike | None = None, active: Iterable[Whole] | None = None
    ) -> NDArray[_np.float64]:
        """Actions (k, act_dim) for observations (k, obs_dim) of the environments `active`
        (default: the whole batch). With `preferences`, a new batch starts first unless
        they equal the current batch's (seeded with the last `reset`'s seed)."""
        if preferences is not None:
            p = _rows(preferences)
            if self._prefs is None or p.shape != self._prefs.shape or not _np.array_equal(p, self._prefs):
                self.reset(p, self._seed)
        obs = _rows(observations)
        act = None if active is None else [_args.whole(i, "active") for i in active]
        return self._call(self._inner.act, obs, act)

    def observe(self, rewards: ArrayLike, active: Iterable[Whole] | None = None) -> None:
        """The vector rewards (k, n_objectives) the last actions of `active` earned."""
        r = _rows(rewards)
        act = None if active is None else [_args.whole(i, "active") for i in active]
        self._call(self._inner.observe, r, act)

    def __repr__(self) -> str:
        if _threading.get_ident() != self._thread:
            return f"<diffmorl.Agent {self.algo} on {self.env_id}, loaded on another thread>"
        return repr(self._inner)


def load_agent(
    run_dir: str | _os.PathLike[str],
    device: str = "cpu",
    sampler: str | None = None,
    steps: Whole | None = None,
    guidance: float | None = None,
    temperature: float | None = None,
    threads: Whole | None = None,
    support: str | None = None,
    return_target: str | None = None,
) -> Agent:
    """Opens a trained run (`diffmorl train`'s output directory, any method) for acting.

    `sampler`, `steps`, `guidance` and `temperature` override DiffMORL's sampling, and
    `support` ("extrapolate", "nearest", "nearest:MARGIN" or "nearest:MARGIN:MIN_UTILITY")
    and `return_target` ("unit" or "front") its conditioning, as `diffmorl eval`'s options
    of those names do. `threads` sets libtorch's thread count (the command line uses 1;
    pass threads=1 to reproduce its numbers to the last digit). Needs the diffmorl-agent
    wheel and libtorch 2.11 (torch==2.11.0)."""
    module = _import_agent_module()
    try:
        inner: diffmorl_agent.Agent = module.load(
            _os.fspath(run_dir), device, sampler,
            _args.optional(steps, "steps", 1),
            None if guidance is None else float(guidance),
            None if temperature is None else float(temperature),
            _args.optional(threads, "threads", 1),
            None if support is None else str(support),
            None if return_target is None else str(return_target),
        )
    except module.AgentError as e:
        raise DiffmorlError(str(e)) from None
    return Agent(inner, module)
