"""The simulation core must not need RL libraries (design_notes §2).

The package registers its Gymnasium ids on import when Gymnasium is installed; the core modules
themselves must import and run with gymnasium, pettingzoo, SB3, torch and supersuit all missing.
"""

import subprocess
import sys

CORE = ["kinematics", "geometry", "sonar", "odometry", "world", "formation", "metrics", "rewards",
        "observations", "config", "trajectories", "policies", "episode", "vector"]
RL = ("gymnasium", "pettingzoo", "stable_baselines3", "torch", "supersuit")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def test_core_imports_and_steps_without_the_rl_stack():
    code = (
        "import sys\n"
        f"sys.modules.update(dict.fromkeys({RL!r}))  # every import of these now raises ImportError\n"
        + "".join(f"import formation_env.{m}\n" for m in CORE)
        + "import numpy as np\n"
        "from formation_env.vector import BatchedFormationEnv\n"
        "venv = BatchedFormationEnv('fujimori2018_large_obstacle', num_worlds=2)\n"
        "obs = venv.reset(seed=0)\n"
        "obs, rew, term, trunc, info = venv.step(np.zeros((2, 3, 2)))\n"
        "print(obs.shape)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(2, 3, 39)"


def test_gymnasium_ids_registered_on_import():
    out = _run("import formation_env, gymnasium; print('formation_env/Follower-v0' in gymnasium.registry)")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


def test_readme_submodules_are_attributes_and_load_lazily():
    """``formation_env.vector`` etc. work after a bare ``import formation_env`` (PEP 562 __getattr__),
    and importing the package loads neither torch nor SB3 nor those submodules."""
    code = (
        "import sys, formation_env\n"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'torchrl', 'formation_env.wrappers',"
        " 'formation_env.vector', 'formation_env.render') if m in sys.modules]\n"
        "print(heavy)\n"
        "print(formation_env.vector.BatchedFormationEnv.__name__, formation_env.wrappers.FollowerEnv.__name__,"
        " formation_env.formation_v0.parallel_env is formation_env.parallel_env,"
        " formation_env.render.Renderer.__name__, 'torch' in sys.modules)\n"
        "try:\n    formation_env.not_a_module\nexcept AttributeError as e:\n    print(e)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "[]"
    assert lines[1] == "BatchedFormationEnv FollowerEnv True Renderer False"
    assert lines[2] == "module 'formation_env' has no attribute 'not_a_module'"


def test_framework_views_without_their_framework_name_the_install_command():
    code = (
        "import sys\n"
        "sys.modules.update(dict.fromkeys(('torchrl', 'tensordict', 'benchmarl')))\n"
        "import formation_env\n"
        "for name in ('torchrl', 'benchmarl'):\n"
        "    try:\n"
        "        getattr(formation_env, name)\n"
        "    except formation_env.DependencyNotInstalled as exc:\n"
        "        print(type(exc).__name__, exc)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2
    assert 'pip install "formation-env[torchrl]"' in lines[0]
    assert 'pip install -e ".[benchmarl]"' in lines[1] and "its own venv" in lines[1]
