from setuptools import find_packages, setup

package_name = 'kapvik_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/planner_node.params.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('LSPB trajectory planner between named configurations of the Kapvik arm, '
                 'with its '
                 'ROS 2 service and action.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'planner_node = kapvik_planner.planner_node:main',
        ],
    },
)
