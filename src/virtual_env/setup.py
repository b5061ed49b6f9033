import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'virtual_env'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), sorted(glob('config/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Haptic workstation maintainers',
    maintainer_email='haptic-workstation@example.org',
    description='Virtual environments of the haptic workstation',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            've_node = virtual_env.ve_node:main',
        ],
    },
)
