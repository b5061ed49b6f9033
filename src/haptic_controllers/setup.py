import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'haptic_controllers'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), sorted(glob('config/*'))),
        (os.path.join('share', PACKAGE, 'models'), sorted(glob('models/*'))),  # isotropic_force
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Haptic workstation maintainers',
    maintainer_email='haptic-workstation@example.org',
    description='Impedance and admittance controllers of the haptic workstation',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'impedance_node = haptic_controllers.impedance_node:main',
            'admittance_node = haptic_controllers.admittance_node:main',
        ],
    },
)
