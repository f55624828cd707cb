"""FMU co-simulation: the plant as an FMI 2.0 or 3.0 FMU.

* :func:`bundled_arm_fmu` / :func:`build_arm_fmu` -- the two-link arm of
  the paper's section 6 (eq. 11) as an FMU (Model Exchange and Co-Simulation), compiled from the C
  source in ``nfblocks/fmu/sources/`` (a link to the repository's
  ``fmus/arm2/``) with the system C compiler.
* :func:`fmu_plant` -- a Model Exchange FMU as a python-control block (with
  its state, time and step events and its parameters), to drop into
  :func:`nfblocks.closed_loop`.
* :func:`cosimulate` -- a co-simulation master for Co-Simulation FMUs in a
  loop of python-control blocks: a fixed step or ``step='auto'`` with an
  error estimate, feedthrough loops solved at each communication point.
* :func:`export` -- the other direction: a Block, or a loop of Blocks (the
  NFN controller, a whole closed loop), as a standalone FMI 2.0 or 3.0 FMU for
  other tools, its binary compiled from the loop's code.

Errors: every problem with an FMU is an :class:`FMUError` (a RuntimeError):
:class:`FMULoadError` for a file that cannot be used and
:class:`FMUValueError` for a refused value or variable (both also
ValueErrors), :class:`FMUCallError` for an FMI call that failed.  An FMU is
native code and runs inside the Python process with the user's rights: load
only FMUs from sources you trust.
"""

from ._build import BuildError, build_arm_fmu, bundled_arm_fmu, cache_dir
from ._fmi import FMUError, FMULoadError, FMUValueError, FMUCallError, FMUTerminated
from ._names import BUNDLED_MAPPING
from ._plant import fmu_plant
from ._master import (cosimulate, Cosimulation, CouplingErrorWarning, CouplingLoopWarning,
                      CouplingLoopError)
from ..blocks.loops import replace_subsystem
from ._export import EXPORT_KINDS, ExportError, export
from ._cli import main

__all__ = ['bundled_arm_fmu', 'build_arm_fmu', 'fmu_plant', 'cosimulate', 'Cosimulation',
           'replace_subsystem',
           'FMUError', 'FMULoadError', 'FMUValueError', 'FMUCallError', 'FMUTerminated',
           'CouplingErrorWarning', 'CouplingLoopWarning', 'CouplingLoopError',
           'BuildError', 'BUNDLED_MAPPING', 'cache_dir', 'main',
           'export', 'ExportError', 'EXPORT_KINDS']
