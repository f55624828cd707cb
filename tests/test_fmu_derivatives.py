"""An FMU's own directional derivatives as the Model Exchange block's
Jacobian: the bundled arm FMU's equal the Python plant's analytic Jacobian,
and linearize_along reports where they came from."""

import numpy as np
import pytest

pytest.importorskip('fmpy')

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402


def test_fmu_jacobian_is_the_analytic_one(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, parameters={'m2': 0.8})
    assert plant.jacobian_kind == 'directional-derivative'
    python = nfb.arm_plant(nfb.TwoLinkArm(m2=0.8))
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.uniform(-2, 2, 4)
        u = rng.uniform(-10, 10, 4)
        got = plant.jacobian(0.3, x, u)
        want = python.jacobian(0.3, x, u)
        for g, w in zip(got, want):
            scale = max(1.0, np.abs(w).max())
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * scale)


def test_linearize_along_reports_the_fmu_derivatives(arm_fmu):
    arm = nfb.TwoLinkArm()
    loop_f = nfb.closed_loop(nfmu.fmu_plant(arm_fmu), nfb.ctpd_controller(arm))
    loop_p = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop_p, np.linspace(0, 1, 11), backend='scheduled')
    lf = nfb.linearize_along(loop_f, resp)
    lp = nfb.linearize_along(loop_p, resp)
    assert lf.block_methods['plant'] == 'directional-derivative'
    assert lf.method == 'analytic'
    np.testing.assert_allclose(lf.A, lp.A, rtol=1e-10, atol=1e-10)


def test_an_fmu_without_derivatives_says_central_differences(arm_fmu, tmp_path):
    import zipfile
    dst = tmp_path / 'noderiv.fmu'
    with zipfile.ZipFile(arm_fmu) as zin, zipfile.ZipFile(dst, 'w') as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == 'modelDescription.xml':
                text = data.decode()
                assert text.count('providesDirectionalDerivative="true"') == 2
                data = text.replace('providesDirectionalDerivative="true"',
                                    'providesDirectionalDerivative="false"').encode()
            zout.writestr(item, data)
    plant = nfmu.fmu_plant(dst)
    assert plant.jacobian_kind == 'central-difference'
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(plant, nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop, np.linspace(0, 0.5, 6), backend='scheduled')
    lin = nfb.linearize_along(loop, resp)
    assert lin.block_methods['plant'] == 'central-difference'
    assert lin.method == 'mixed'
    # and the central differences are close to the FMU's own derivatives
    exact = nfmu.fmu_plant(arm_fmu).jacobian(0.0, resp.states[:4, -1], np.zeros(4))
    approx = plant.jacobian(0.0, resp.states[:4, -1], np.zeros(4))
    np.testing.assert_allclose(approx[0], exact[0], rtol=1e-6, atol=1e-6)
