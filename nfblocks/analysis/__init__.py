"""Analysis of runs: linearization along trajectories and the Lyapunov
monitor of eq. (25)."""

from .linearize import *  # noqa: F401,F403
from .linearize import __all__  # noqa: F401
