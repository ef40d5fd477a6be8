"""The install layout: the environment's core runs on gymnasium, numpy, scipy, numba and
matplotlib alone; RL, MPC, Ray and video are extras; the console scripts point at real CLIs."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
CORE = {"gymnasium", "numpy", "scipy", "numba", "matplotlib"}
#: Everything an extra brings; none of it may be imported by the core.
EXTRA_MODULES = ("torch", "stable_baselines3", "sb3_contrib", "tensorboard", "ray", "casadi", "moviepy",
                 "rl_zoo3", "yaml", "tqdm", "rich", "pydantic")  # fmt: skip


def _name(req: str) -> str:
    for sep in "<>=!~[; ":
        req = req.split(sep)[0]
    return req.lower()


def test_core_dependencies_are_the_five():
    """pyproject's required dependencies are exactly the environment's five."""
    assert {_name(r) for r in PYPROJECT["project"]["dependencies"]} == CORE


def test_extras_hold_the_heavy_dependencies():
    """torch, SB3, sb3-contrib, TensorBoard sit in ``rl``; casadi in ``mpc``; Ray, moviepy, rl_zoo3 in theirs."""
    extras = {k: {_name(r) for r in v} for k, v in PYPROJECT["project"]["optional-dependencies"].items()}
    assert {"torch", "stable-baselines3", "sb3-contrib", "tensorboard", "pydantic"} <= extras["rl"]
    assert "casadi" in extras["mpc"]
    assert "ray" in extras["ray"]
    assert "moviepy" in extras["video"]
    assert "rl_zoo3" in extras["zoo"]


def test_console_scripts_resolve_to_callables():
    """Every console script names an importable module and a callable ``main``."""
    for name, target in PYPROJECT["project"]["scripts"].items():
        module, attr = target.split(":")
        assert callable(getattr(importlib.import_module(module), attr)), name


def test_env_and_controllers_run_without_any_extra():
    """In a child process where every extra's module is unimportable: ``import usv_gym``,
    ``gym.make``, a step, MBC's predict and an rgb_array frame all work."""
    code = textwrap.dedent(f"""
        import importlib.abc, sys
        BLOCKED = {EXTRA_MODULES!r}
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError(f"blocked: {{name}}")
                return None
        sys.meta_path.insert(0, Block())
        import gymnasium as gym
        import usv_gym
        from baselines import MBC
        env = gym.make("UnderactuatedUSV-v0", render_mode="rgb_array")
        obs, info = env.reset(seed=0)
        mbc = MBC(env)
        for _ in range(5):
            obs, r, term, trunc, info = env.step(mbc.predict(obs)[0])
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3, frame.shape
        loaded = [m for m in sys.modules if m.split(".")[0] in BLOCKED]
        assert not loaded, loaded
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


def test_agents_without_the_rl_extra_says_which_extra_to_install():
    """With SB3 unimportable, ``import agents`` fails at once with the pip command of the rl extra."""
    code = textwrap.dedent("""
        import importlib.abc, sys
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("stable_baselines3", "torch"):
                    raise ImportError(f"blocked: {name}")
                return None
        sys.meta_path.insert(0, Block())
        try:
            import agents
        except ImportError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "pip install 'usv-gym[rl]'" in out.stdout and "stable_baselines3" in out.stdout
