"""nfblocks: adaptive neuro-fuzzy trajectory-tracking control of robot
manipulators, built as python-control blocks.

Reference: D. C. Theodoridis, Y. S. Boutalis, M. A. Christodoulou, "A new
adaptive neuro-fuzzy controller for trajectory tracking of robot
manipulators", Int. J. Robotics and Automation 26(1), 2011.
"""

from .arm import (Manipulator, Friction, TwoLinkArm, PlanarArm,
                  ThreeLinkArm, numerical_jacobians)
from .plant import arm_plant
from .reference import (sinusoid_reference, quintic_reference,
                        function_reference)
from .error import filtered_error
from .disturbances import (Constant, Sinusoid, Window, SignalSum,
                          FunctionSignal, disturbance, constant_disturbance)
from .robust import robust_term
from .ctpd import ctpd_controller
from .loops import torque_sum, closed_loop
from .simulation import simulate
from .regressors import sigmoid, SigmoidTerms
from .nfn import NFN, nfn_estimator
from .nn import OneLayerNN, nn_estimator
from . import scenarios
from .fmu import fmu_plant, cosimulate


from ._compiled import compile_loop
from .analysis import (linearize_along, linearize_at, TrajectoryLinearization,
                       plot_frozen_poles, lyapunov_monitor, LyapunovMonitor,
                       plot_lyapunov, fit_reference_weights, robot_function)

__version__ = '0.1.0'
