"""The wheels ship their type information: maturin puts `diffmorl/_core.pyi` and
`diffmorl/py.typed` (from crates/py/python/diffmorl) and, for the pure-Rust diffmorl-agent,
crates/py-agent/diffmorl_agent.pyi as `diffmorl_agent/__init__.pyi` with a `py.typed` of its
own into them. scripts/python-test.sh checks the stubs against the modules (mypy.stubtest)."""

import importlib.util
import pathlib


def package_dir(name):
    spec = importlib.util.find_spec(name)  # without importing it (diffmorl_agent loads libtorch)
    assert spec is not None and spec.origin is not None, f"{name} is not installed"
    return pathlib.Path(spec.origin).parent


def test_the_wheels_ship_stubs_and_py_typed():
    core = package_dir("diffmorl")
    assert (core / "py.typed").is_file() and (core / "_core.pyi").is_file()
    agent = package_dir("diffmorl_agent")
    assert (agent / "py.typed").is_file() and (agent / "__init__.pyi").is_file()
