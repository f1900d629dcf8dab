from setuptools import find_packages, setup

package_name = 'achord_common'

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
    description='What every ACHORD node shares: data classes, QoS, parameters, entry point.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
