"""
The optional mypyc build of the core (setup.py ``COMPILED_MODULES``) is the same code.

The package is built with ``FRICTION_DRIVE_AXIS_MYPYC=1 setup.py build`` from a copy of the
sources, as ``make compiled`` and a colcon build with that variable do. Run from that build,
every listed module must be an extension module, closed-loop runs (noise and friction on) must
equal the interpreted ones bit for bit, and the core's unit tests must pass again.
"""

import ast
import importlib
import os
from pathlib import Path
import shutil
import subprocess
import sys

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.config.schema import to_flat
from friction_drive_axis.core.control.tuning import tuned_pid
from friction_drive_axis.core.simulation.closed_loop import SIGNALS, simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
import numpy as np
import pytest

pytest.importorskip('mypyc', reason='mypy (with mypyc) is a test dependency')
ROOT = Path(__file__).resolve().parent.parent
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'config', 'friction_drive_axis')

# each case: overrides of config/axis_sim.yaml; together they cover every compiled module
CASES = {
    'defaults': {},
    '10kHz': {'shared.rate_hz': 10000.0,
              **{f'controller.pid.{k}': v for k, v in to_flat(tuned_pid(10000.0)).items()}},
    'profile-load-realtime': {'controller.profile.max_velocity_m_s': 2e-6,
                              'controller.profile.max_acceleration_m_s2': 1e-3,
                              'driver.plant.load.amplitude_n': 0.01,
                              'shared.clock_mode': 'realtime'},
}

RUN_CASES = """
import sys
import numpy as np
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
sys.path.insert(0, sys.argv[1])
from test_core_compiled import case_config, CASES, compiled_modules, PLAN
not_compiled = [m.__name__ for m in compiled_modules() if not m.__file__.endswith('.so')]
assert not not_compiled, f'interpreted, not compiled: {not_compiled}'
np.savez(sys.argv[2], **{name: np.concatenate([simulate(case_config(name), PLAN).signals[s]
                                               for s in %r]) for name in CASES})
"""

PLAN = make_plan(step_sizes('reverse', 25e-9, 3), 0.3, start_s=0.1)


def case_config(name):
    """Return the configuration of one case."""
    return with_overrides(load_params_file(ROOT / 'config' / 'axis_sim.yaml'), CASES[name])


def compiled_modules():
    """Import and return the modules setup.py lists in ``COMPILED_MODULES``."""
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    names = next(ast.literal_eval(node.value) for node in tree.body
                 if isinstance(node, ast.Assign) and any(
                     getattr(t, 'id', None) == 'COMPILED_MODULES' for t in node.targets))
    return [importlib.import_module(f'friction_drive_axis.{m}') for m in names]


@pytest.fixture(scope='module')
def compiled_lib(tmp_path_factory):
    """Build the compiled package tree once and return its directory."""
    work = tmp_path_factory.mktemp('mypyc')
    src = work / 'src'
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.so'))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    lib = work / 'lib'
    env = dict(os.environ, FRICTION_DRIVE_AXIS_MYPYC='1')
    build = subprocess.run([sys.executable, 'setup.py', '--quiet', 'build', '--build-base',
                            str(work / 'build'), '--build-lib', str(lib)],
                           cwd=src, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return lib


def run_from(lib, args, cwd, **kwargs):
    """Run Python with the compiled tree first on the path (and not the source tree)."""
    env = dict(os.environ, PYTHONPATH=str(lib))
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600, **kwargs)


@pytest.mark.slow
def test_compiled_runs_equal_interpreted_runs_bit_for_bit(compiled_lib, tmp_path):
    assert not any(m.__file__.endswith('.so') for m in compiled_modules())  # reference side
    out = tmp_path / 'compiled.npz'
    proc = run_from(compiled_lib, ['-c', RUN_CASES % (SIGNALS,), str(ROOT / 'test'), str(out)],
                    cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    compiled = np.load(out)
    for name in CASES:
        result = simulate(case_config(name), PLAN)
        reference = np.concatenate([result.signals[s] for s in SIGNALS])
        assert compiled[name].tobytes() == reference.tobytes(), name
        # the runs moved (reverse steps of 25 nm) against pre-rolling friction
        assert np.ptp(result.x_true_m) > 20e-9 and np.any(result.friction_n != 0.0)


@pytest.mark.slow
def test_core_unit_tests_pass_on_the_compiled_build(compiled_lib, tmp_path):
    tests = sorted(str(p) for p in (ROOT / 'test').glob('test_core_*.py')
                   if p.name != Path(__file__).name)
    proc = run_from(compiled_lib, ['-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                                   '--rootdir', str(ROOT), *tests], cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-4000:]
    assert ' passed' in proc.stdout
