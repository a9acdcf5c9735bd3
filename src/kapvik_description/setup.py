from setuptools import find_packages, setup

package_name = 'kapvik_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         ['config/kapvik.yaml', 'config/description_node.params.yaml',
          # the MoveIt 2 configuration (make moveit, docs/moveit.md)
          'config/kapvik.srdf', 'config/moveit_controllers.yaml', 'config/joint_limits.yaml']),
        ('share/' + package_name + '/urdf', ['urdf/kapvik.urdf']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('Robot description of the Kapvik arm: the YAML source of truth, its typed '
                 'loader, '
                 'the generated URDF and the /robot_description publisher.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'description_node = kapvik_description.description_node:main',
        ],
    },
)
