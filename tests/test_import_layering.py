"""The simulation core must not import RL libraries (design_notes §2)."""

import subprocess
import sys

CORE = ["kinematics", "geometry", "sonar", "odometry", "world", "formation", "metrics", "rewards",
        "observations", "config", "trajectories", "policies", "episode"]


def test_core_imports_no_rl_stack():
    code = (
        "import sys\n"
        + "".join(f"import formation_env.{m}\n" for m in CORE)
        + "rl = ('gymnasium', 'pettingzoo', 'stable_baselines3', 'torch', 'supersuit')\n"
        "bad = [m for m in rl if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"core imported {out.stdout.strip()}"
