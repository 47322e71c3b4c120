"""ament_python build script for friction_drive_axis."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE_NAME = 'friction_drive_axis'

# ---------------------------------------------------------------------------------------------
# Executables: the ONE list of console scripts ('name = module:function'). Each issue that
# implements an executable adds its line here; test/test_colcon_build.py reads this list.
# ---------------------------------------------------------------------------------------------
CONSOLE_SCRIPTS = [
    'driver = friction_drive_axis.nodes.entry_points:driver',
    'controller = friction_drive_axis.nodes.entry_points:controller',
    'simulate = friction_drive_axis.cli.simulate:main',
    'design_report = friction_drive_axis.cli.design_report:main',
    'step_sequencer = friction_drive_axis.nodes.entry_points:step_sequencer',
    'bringup = friction_drive_axis.cli.bringup:main',
    'recorder = friction_drive_axis.nodes.entry_points:recorder',
    'analyze_bag = friction_drive_axis.cli.analyze_bag:main',
    'axis_container = friction_drive_axis.nodes.entry_points:axis_container',
    'study = friction_drive_axis.cli.study:main',
    'tune = friction_drive_axis.cli.tune:main',
]

# ---------------------------------------------------------------------------------------------
# Optional compiled core. With FRICTION_DRIVE_AXIS_MYPYC=1 (and mypy, a C compiler and the
# Python headers at hand) these ROS-free modules of the servo tick are also compiled with mypyc;
# the .py files stay the one implementation, the compiled build gives the same results bit for
# bit (test/test_core_compiled.py). `make compiled` builds it into build/compiled for the bench.
# ---------------------------------------------------------------------------------------------
COMPILED_MODULES = ['core.plant.actuator', 'core.plant.encoder', 'core.plant.friction',
                    'core.plant.model', 'core.control.controller', 'core.control.filters',
                    'core.control.excitation', 'core.control.imc', 'core.control.pid',
                    'core.control.playout', 'core.control.reference', 'core.control.nominal',
                    'core.control.scheduled', 'core.control.friction_comp',
                    'core.control.setpoints', 'core.simulation.closed_loop', 'timebase']


def compiled_extensions():
    """Return the mypyc extensions when FRICTION_DRIVE_AXIS_MYPYC=1, else none."""
    if os.environ.get('FRICTION_DRIVE_AXIS_MYPYC') != '1':
        return []
    from mypyc.build import mypycify
    return mypycify([f'{PACKAGE_NAME}/{name.replace(".", "/")}.py' for name in COMPILED_MODULES],
                    opt_level='3')


setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        ('share/' + PACKAGE_NAME + '/config',
         sorted(path for path in glob('config/*') if os.path.isfile(path))),
        ('share/' + PACKAGE_NAME + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest', 'control', 'rosbags', 'mypy', 'import-linter']},
    ext_modules=compiled_extensions(),
    zip_safe=True,
    maintainer='friction_drive_axis maintainers',
    maintainer_email='friction-drive-axis@example.com',
    description='Drive, control, test and record one friction-drive positioning axis.',
    license='Apache-2.0',
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
