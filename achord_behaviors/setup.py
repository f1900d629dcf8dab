from setuptools import find_packages, setup

package_name = 'achord_behaviors'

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
    description='Return to comms, goal arbitration and frontier exploration.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'return_to_comms = achord_behaviors.node:main',
            'goal_arbiter = achord_behaviors.goal_arbiter_node:main',
            'explorer = achord_behaviors.explorer_node:main',
        ],
    },
)
