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
    'driver = friction_drive_axis.nodes.driver:main',
    'controller = friction_drive_axis.nodes.controller:main',
    'simulate = friction_drive_axis.cli.simulate:main',
    'design_report = friction_drive_axis.cli.design_report:main',
    'step_sequencer = friction_drive_axis.nodes.step_sequencer:main',
    'bringup = friction_drive_axis.cli.bringup:main',
    'recorder = friction_drive_axis.nodes.recorder:main',
    'analyze_bag = friction_drive_axis.cli.analyze_bag:main',
]

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        ('share/' + PACKAGE_NAME + '/config',
         sorted(path for path in glob('config/*') if os.path.isfile(path))),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='friction_drive_axis maintainers',
    maintainer_email='friction-drive-axis@example.com',
    description='Drive, control, test and record one friction-drive positioning axis.',
    license='Apache-2.0',
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
