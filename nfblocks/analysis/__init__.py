"""Analysis of runs: linearization along trajectories
(:mod:`.linearize`) and the Lyapunov monitor of eq. (25)
(:mod:`.lyapunov`)."""

from .linearize import (FD_STEP, TrajectoryLinearization, linearize_along,
                        linearize_at, plot_frozen_poles, BlockTrajectory,
                        block_trajectory)
from .lyapunov import (robot_function, ReferenceWeights,
                       fit_reference_weights, LyapunovMonitor,
                       lyapunov_monitor)
from ..plotting import plot_lyapunov

__all__ = ['FD_STEP', 'TrajectoryLinearization', 'linearize_along',
           'linearize_at', 'plot_frozen_poles', 'BlockTrajectory',
           'block_trajectory', 'robot_function', 'ReferenceWeights',
           'fit_reference_weights', 'LyapunovMonitor', 'lyapunov_monitor',
           'plot_lyapunov']
