from setuptools import find_packages, setup

package_name = 'kapvik_foxglove_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         ['config/foxglove_bridge.params.yaml', 'config/kapvik.foxglove-layout.json']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('Live view of the Kapvik arm graph in Foxglove: a WebSocket bridge on '
                 'foxglove-sdk.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'foxglove_bridge = kapvik_foxglove_bridge.bridge_node:main',
        ],
    },
)
