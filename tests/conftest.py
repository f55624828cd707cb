import os
import shutil
import subprocess
import zipfile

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


# The FMI 2.0 functions the test FMUs do not support (FMU state, directional
# derivatives): appended to their C sources by build_c_fmu.
_UNSUPPORTED_C = r'''
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
    const fmi2ValueReference b[], size_t nb, const fmi2Real d[], fmi2Real e[])
{ (void)c; (void)a; (void)na; (void)b; (void)nb; (void)d; (void)e; return fmi2Error; }
'''


@pytest.fixture(scope='session')
def build_c_fmu():
    """``build(folder, name, c_source, model_description)``: compile one C
    file (with the stubs of ``_UNSUPPORTED_C`` appended) against fmpy's FMI
    headers, zip it with its modelDescription.xml
    as ``folder/<name>.fmu``, check it with fmpy's validator and return its
    path.  Skips without fmpy or a C compiler."""
    fmpy = pytest.importorskip('fmpy')
    from fmpy.validation import validate_fmu
    cc = shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')
    if cc is None:
        pytest.skip('no C compiler')
    headers = os.path.join(os.path.dirname(fmpy.__file__), 'c-code')

    def build(folder, name, c_source, model_description):
        src = folder / f'{name}.c'
        src.write_text(c_source + _UNSUPPORTED_C)
        lib = folder / f'{name}{fmpy.sharedLibraryExtension}'
        subprocess.run([cc, '-shared', '-fPIC', '-O2', '-I', headers,
                        str(src), '-o', str(lib), '-lm'], check=True)
        path = folder / f'{name}.fmu'
        with zipfile.ZipFile(path, 'w') as zf:
            zf.writestr('modelDescription.xml', model_description)
            zf.write(lib, f'binaries/{fmpy.platform}/{lib.name}')
        assert validate_fmu(str(path)) == []
        return path
    return build
