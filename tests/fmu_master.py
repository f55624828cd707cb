"""A two-FMU co-simulation master written with fmpy alone, run by
tests/test_fmu_export.py in a fresh process in which nfblocks, numba,
llvmlite and CyRK cannot be imported (an import of any of them raises).

    python fmu_master.py PLANT.fmu CONTROLLER.fmu STEP T PARAMS_JSON OUT.npy

The plant is the bundled arm FMU (inputs tau1, tau2; outputs q1, q2, dq1,
dq2), the controller an FMU exported by nfblocks (inputs q[i], dq[i];
outputs tau[i]).  The coupling is nfblocks.cosimulate's default: the
plant's inputs are held at the step average extrapolated from the last two
points, and the controller gets its inputs' slope over the step through
fmi2SetRealInputDerivatives.  PARAMS_JSON sets controller parameters
(``{"Kp": 400}``).  OUT.npy holds rows (t, q1, q2, tau1, tau2, nfblocks
importable?).
"""
import importlib.abc
import json
import sys


class _Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('nfblocks', 'numba', 'llvmlite', 'CyRK'):
            raise ImportError(f'{name} cannot be imported in this process')


def slave(path, name, params=None):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if params:
        s.setReal([vr[k] for k in params], [float(v) for v in params.values()])
    s.exitInitializationMode()
    return s, vr


def main(plant, controller, h, T, params, out):
    import numpy as np
    arm, va = slave(plant, 'plant')
    ctl, vc = slave(controller, 'controller', json.loads(params))
    h, n = float(h), int(round(float(T) / float(h)))
    qa = [va[k] for k in ('q1', 'q2', 'dq1', 'dq2')]
    ta = [va['tau1'], va['tau2']]
    qc = [vc[k] for k in ('q[0]', 'q[1]', 'dq[0]', 'dq[1]')]
    tc = [vc['tau[0]'], vc['tau[1]']]
    rows = np.empty((n + 1, 6))
    q, prev, t = np.array(arm.getReal(qa)), None, 0.0
    for k in range(n + 1):
        ctl.setReal(qc, list(q))
        tau = np.array(ctl.getReal(tc))
        rows[k] = (t, q[0], q[1], tau[0], tau[1], 'nfblocks' in sys.modules)
        if k == n:
            break
        hold = tau if prev is None else tau + 0.5 * (tau - prev)
        prev = tau
        arm.setReal(ta, list(hold))
        arm.doStep(t, h)
        q1 = np.array(arm.getReal(qa))
        ctl.setRealInputDerivatives(qc, [1] * 4, list((q1 - q) / h))
        ctl.doStep(t, h)
        q, t = q1, (k + 1) * h
    for s in (arm, ctl):
        s.terminate()
        s.freeInstance()
    np.save(out, rows)


if __name__ == '__main__':
    # only when run as the script (pytest imports this file for doctests)
    sys.meta_path.insert(0, _Blocked())
    main(*sys.argv[1:])
