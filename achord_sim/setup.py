from setuptools import find_packages, setup

package_name = 'achord_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ACHORD maintainers',
    maintainer_email='achord-maintainers@example.org',
    description='Multi-robot mission simulation for the ACHORD suite.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'traffic_generator = achord_sim.traffic_node:main',
            'mission_monitor = achord_sim.monitor_node:main',
            'mission_recorder = achord_sim.recorder_node:main',
            'mission = achord_sim.mission:main',
            'world = achord_sim.world_node:main',
        ],
    },
)
