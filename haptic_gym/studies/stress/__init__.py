"""Stress-testing a PC with learned operators (``haptic-gym stress``).

- :mod:`.plan`: the reward emphases, the population and the budget's split;
- :mod:`.train`: measuring this machine and training the population, resumably;
- :mod:`.evaluate`: the operators and the scripted cells on a leaderboard run of their own;
- :mod:`.report`: the worst cases, the figure, the Markdown and HTML reports;
- :mod:`.run`: :func:`run_stress`, all of it in one call.

See ``docs/agents.md``, "Stress-testing a PC".
"""

from haptic_gym.studies.stress.plan import EMPHASES, METRICS, parse_budget
from haptic_gym.studies.stress.run import StressResult, run_stress

__all__ = ["EMPHASES", "METRICS", "StressResult", "parse_budget", "run_stress"]
