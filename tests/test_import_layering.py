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
