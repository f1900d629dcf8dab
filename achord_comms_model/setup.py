from setuptools import find_packages, setup

package_name = 'achord_comms_model'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ACHORD maintainers',
    maintainer_email='achord-maintainers@example.org',
    description='Propagation model, mesh bottleneck SNR, connectivity maps and the IRM graph.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'comms_model = achord_comms_model.comms_model_node:main',
            'irm_server = achord_comms_model.irm_server_node:main',
            'fit = achord_comms_model.fit_command:main',
        ],
    },
)
