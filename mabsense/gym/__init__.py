"""mabsense as a Gymnasium environment, scored against certified optima (issue 22).

Needs the ``gym`` extra: ``pip install 'mabsense[gym]'`` (gymnasium >= 1.0).

    import gymnasium
    import mabsense.gym

    env = gymnasium.make("mabsense/Monitoring-Case1-v0", oracle_horizon=4)
    obs, info = env.reset(seed=0)

* :class:`MonitoringEnv` — the environment (``mabsense.gym.env``: spaces, reward,
  seeding, the oracle's info keys);
* the registered ids (``mabsense.gym.registry``): ``mabsense/Monitoring-v0`` for any
  problem, ``mabsense/Monitoring-Case1-v0`` and ``-Case2-v0`` (``-Case2Slow-v0``,
  ``-Case2Fast-v0``) for the paper's 6 x 6 instances;
* :class:`Oracle`, :func:`score`, :func:`episode_regret` — the scoring
  (``mabsense.interop.oracle``; they need no gymnasium).

Tutorial: docs/tutorials/gym.md.
"""

try:
    import gymnasium  # noqa: F401 (only to fail early with the extra's name)
except ImportError as error:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError("mabsense.gym needs gymnasium: pip install 'mabsense[gym]'") from error

from mabsense.gym.env import CellActions, MonitoringEnv
from mabsense.gym.registry import PAPER_IDS, make_paper_env, register_envs
from mabsense.interop.oracle import OPTIMAL_TOLERANCE, Oracle, Score, episode_regret, score

__all__ = [
    "OPTIMAL_TOLERANCE",
    "PAPER_IDS",
    "CellActions",
    "MonitoringEnv",
    "Oracle",
    "Score",
    "episode_regret",
    "make_paper_env",
    "register_envs",
    "score",
]

register_envs()
