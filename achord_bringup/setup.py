from glob import glob

from setuptools import find_packages, setup

package_name = 'achord_bringup'
share = 'share/' + package_name

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        (share, ['package.xml']),
        # The deployments (config/ at the workspace root is a symlink to this folder) and the
        # launch files, found by name: $(ros2 pkg prefix achord_bringup)/share/achord_bringup/.
        (share + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        (share + '/config/worlds', glob('config/worlds/*.yaml')),
        (share + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ACHORD maintainers',
    maintainer_email='achord-maintainers@example.org',
    description='One-process robot bring-up for the ACHORD suite.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'robot = achord_bringup.robot:main',
        ],
    },
)
