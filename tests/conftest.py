import os

import matplotlib
import numpy as np
import pytest

matplotlib.use('Agg')


@pytest.fixture
def rng():
    return np.random.default_rng(20110101)


@pytest.fixture(scope='session')
def arm_fmu(tmp_path_factory):
    """The bundled FMU, built once per test session into a fresh cache
    directory (so the tests also exercise the build on first use)."""
    from nfblocks import fmu as nfmu
    old = os.environ.get('NFBLOCKS_CACHE_DIR')
    os.environ['NFBLOCKS_CACHE_DIR'] = str(
        tmp_path_factory.mktemp('nfblocks-cache'))
    try:
        yield nfmu.bundled_arm_fmu()
    finally:
        if old is None:
            os.environ.pop('NFBLOCKS_CACHE_DIR', None)
        else:
            os.environ['NFBLOCKS_CACHE_DIR'] = old
