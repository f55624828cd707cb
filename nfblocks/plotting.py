"""Figures of closed-loop runs: tracking, errors, torques, weights, Lyapunov.

Every function returns the matplotlib ``Figure`` (so a script can save or
tweak it), imports matplotlib only when called and works headless (the Agg
backend).

=============================  ==============================================
function                       figure
=============================  ==============================================
:func:`plot_tracking`          desired ``qd_i`` and actual ``q_i``, one panel
                               per joint
:func:`plot_errors`            tracking errors ``e_i = qd_i - q_i`` (eq. 13),
                               one panel per joint, zoomed past the start-up
                               transient, with a full-scale strip whenever the
                               zoom clips it
:func:`plot_torques`           applied torques ``tau_i`` (eq. 18), one panel
                               per joint, zoomed and with full-scale strips
                               as the errors
:func:`plot_weight_norms`      NFN: the projections ``|Xf_i . W_il|`` bounded
                               by the weight hopping of eq. (31) against
                               ``M_fi``, and ``||W_i||``; one-layer NN:
                               ``||W||`` (eq. 38)
:func:`plot_weights`           raw weight trajectories of an estimator
:func:`plot_lyapunov`          the Lyapunov function (25) and ``||r||``
                               against the bound of Theorem 2 (also
                               :func:`nfblocks.analysis.plot_lyapunov`)
:func:`signal`                 one output trace of a response, by name
=============================  ==============================================

The arm itself: :func:`animate_arm` draws the arm in motion with the
desired tip path (saved as GIF, or MP4 where ffmpeg exists), and
:func:`plot_arm` one instant of it, for any :class:`nfblocks.PlanarArm`.

Runs and joints
---------------
:func:`plot_tracking`, :func:`plot_errors` and :func:`plot_torques` take a
python-control ``TimeResponseData``, a list of them or a dict ``{label:
response}`` (labels default to the responses' ``sysname``).  They read
outputs by nfblocks' signal names and find the number of joints from
whichever of ``q[i]``, ``e[i]``, ``tau[i]`` the (first) response has, in
that order, so a hand-built loop that exposes only ``e[i]`` and ``tau[i]``
plots its errors and torques; every run of one figure must have the same
number of joints.  Joints are 0-based in arguments (``joints=[1]``) and
1-based in the figures (``e2``, "joint 2"), as in the paper.

Style
-----
One style, :data:`STYLE`, for every figure: a figure width, a panel height,
font sizes, a colour and line style per run (run ``k`` gets colour
``k mod 8`` and line style ``k mod 4``), the desired trajectory as a wide
grey line, event windows shaded light grey, bounds dashed, a light grid.
Each figure has one legend, outside the axes on the right of the figure, so
no legend covers a curve; an event window (``window=(t0, t1)``) is shaded in
every panel and listed in that legend (``window_label=``, default "event
window").

The panels are placed once, when the figure is made, from the sizes of
its texts: each side of a panel gets the room of its tick labels, axis
labels and titles, a panel's full-scale strips stand clear of it, and the
legend has a column of its own.  The figures have no layout engine, so
drawing or saving one measures nothing; a figure changed afterwards (other
limits or labels) keeps its layout, which ``fig.subplots_adjust`` can
change.
"""

from __future__ import annotations

from . import _plots_base
from ._animation import animate_arm, plot_arm
from ._plots_analysis import plot_lyapunov, plot_weight_norms, plot_weights
from ._plots_base import signal
from ._plots_run import plot_errors, plot_torques, plot_tracking

__all__ = ['STYLE', 'signal', 'plot_tracking', 'plot_errors', 'plot_torques',
           'plot_weight_norms', 'plot_weights', 'plot_lyapunov',
           'animate_arm', 'plot_arm']

#: The style of every figure of this module (and of :func:`plot_lyapunov`).
STYLE = _plots_base.STYLE
