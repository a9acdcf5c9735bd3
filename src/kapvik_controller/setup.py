from setuptools import find_packages, setup

package_name = 'kapvik_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/controller_node.params.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description='100 Hz computed-torque controller of the Kapvik arm.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'controller_node = kapvik_controller.controller_node:main',
        ],
    },
)
