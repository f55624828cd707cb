"""Parameter sweeps and Monte Carlo studies of a loop: :func:`sweep`.

One built loop serves a whole sweep: each run is
``nfblocks.simulate(loop, ..., params=setting)``, so the compiled backend is
built once (per process) and every setting only changes the params the
blocks declare (the torque sum's ``Kv``, the NFN's ``Df``, the plant's
``masses``, ...).

* :func:`grid` -- the cartesian product of lists of values (deterministic
  order: the last name varies fastest);
* :func:`samples` -- ``n`` seeded random settings drawn from distributions
  (:func:`uniform`, :func:`normal`, :func:`loguniform`, :func:`choice`); run
  ``i`` is drawn from its own stream ``SeedSequence(seed, spawn_key=(i,))``,
  so the settings do not depend on the number of workers, and the first
  ``k`` of ``samples(n, ...)`` are those of ``samples(k, ...)``;
* :func:`sweep` -- runs them serially, on any
  :class:`concurrent.futures.Executor`, on its own process pool
  (``workers=N``) or on a Dask cluster (a ``dask.distributed.Client``),
  appends each record to a JSON-lines file as it arrives (``out=``) and
  resumes from it;
* :class:`SweepResult` -- the records, sorted by run index.

Examples
--------
>>> import nfblocks as nfb
>>> s = nfb.scenarios.build(2, 'ctpd', T=0.5)
>>> res = nfb.sweep(s, nfb.grid(Kp=[100.0, 400.0]), backend='scheduled')
>>> len(res), [r['status'] for r in res]
(2, ['ok', 'ok'])
>>> res.best('mse[0]')['setting']
{'Kp': 400.0}
"""

from ._settings import (Distribution, Grid, Samples, choice, grid,
                        loguniform, normal, samples, uniform)
from ._results import SweepResult, read_records, tracking_metrics
from ._run import RUN_KEYS, SweepTimeout, SweepWorkersDied, sweep
from ._spec import load_spec, plot_sweep, run_spec, summary
from ..io import save, load  # noqa: F401  (exported by nfblocks)

__all__ = ['sweep', 'grid', 'samples', 'uniform', 'normal', 'loguniform',
           'choice', 'Grid', 'Samples', 'Distribution', 'SweepResult',
           'SweepTimeout', 'SweepWorkersDied', 'RUN_KEYS', 'tracking_metrics',
           'read_records', 'load_spec',
           'run_spec', 'summary', 'plot_sweep', 'save', 'load']
