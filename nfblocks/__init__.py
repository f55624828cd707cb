"""nfblocks: adaptive neuro-fuzzy trajectory-tracking control of robot
manipulators, built as python-control blocks.

Reference: D. C. Theodoridis, Y. S. Boutalis, M. A. Christodoulou, "A new
adaptive neuro-fuzzy controller for trajectory tracking of robot
manipulators", Int. J. Robotics and Automation 26(1), 2011.
"""

from .blocks._block import Block, ParamSpec, param, initial_state
from .blocks._events import Events, EventInfo, EventResult
from .blocks.kinds import (ArmPlantBlock, EstimatorBlock,
                           ModelBasedControllerBlock)
from .models.arm import (Manipulator, Friction, TwoLinkArm, PlanarArm,
                         ThreeLinkArm, numerical_jacobians)
from .models.serial import SerialArm
from .blocks.plant import arm_plant
from .blocks.reference import (sinusoid_reference, quintic_reference,
                               function_reference, check_reference_limits)
from .blocks.error import filtered_error
from .blocks.disturbances import (Constant, Sinusoid, Window, SignalSum,
                                  FunctionSignal, disturbance,
                                  constant_disturbance)
from .blocks.robust import robust_term
from .blocks.ctpd import ctpd_controller
from .blocks.loops import torque_sum, closed_loop, replace_subsystem
from .blocks.saturation import torque_saturation
from .blocks.design import nfn_centres
from .blocks.regressors import sigmoid, SigmoidTerms
from .blocks.nfn import NFN, nfn_estimator
from .blocks.nn import OneLayerNN, nn_estimator
from .engine.simulation import (simulate, BackendNotice, SimulationError,
                                SimulationDiverged, SimulationTimeout,
                                SimulationInterrupted, RunInfo)
from .engine.compiled import compile_loop
from .paper import scenarios
from .fmu import fmu_plant, cosimulate
from .analysis import (linearize_along, linearize_at, TrajectoryLinearization,
                       plot_frozen_poles, lyapunov_monitor, LyapunovMonitor,
                       plot_lyapunov, fit_reference_weights, robot_function)
from .sweeps import (sweep, grid, samples, uniform, normal, loguniform, choice,
                    SweepResult, save, load)
from . import plotting

from ._version import __version__  # noqa: F401

# ``import nfblocks.scenarios`` is ``nfblocks.paper.scenarios`` (as the
# attribute ``nfblocks.scenarios`` is)
import sys as _sys
_sys.modules[__name__ + '.scenarios'] = scenarios
del _sys
