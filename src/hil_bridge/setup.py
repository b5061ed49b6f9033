import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'hil_bridge'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'),
         sorted(f for f in glob('config/*') if os.path.isfile(f))),
        (os.path.join('share', PACKAGE, 'config', 'lab'), sorted(glob('config/lab/*.yaml'))),
        (os.path.join('share', PACKAGE, 'scenarios'), sorted(glob('scenarios/*'))),
        (os.path.join('share', PACKAGE, 'maps'), sorted(glob('maps/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Haptic workstation maintainers',
    maintainer_email='haptic-workstation@example.org',
    description='Signal layer between the haptic control graph and real or simulated hardware',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'force_sensor_node = hil_bridge.force_sensor_node:main',
            'torque_guard_node = hil_bridge.torque_guard_node:main',
            'udp_rig_node = hil_bridge.udp_rig_node:main',
            'udp_sim_target = hil_bridge.udp_sim_target:main',
            'recorder_node = hil_bridge.recorder_node:main',
            'haptic_experiment = hil_bridge.workbench.experiment:main',
            'workstation = hil_bridge.workstation:entry',
            'haptic_ctl = hil_bridge.ctl:main',
            'haptic_monitor = hil_bridge.monitor:main',
        ],
    },
)
