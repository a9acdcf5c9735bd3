from setuptools import find_packages, setup

package_name = 'kapvik_recording'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         ['config/recorder_node.params.yaml', 'config/replay_node.params.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('MCAP recording of the Kapvik arm graph: bag writer and reader, schemas, '
                 'recorder and replay nodes, /tf, plots.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'recorder_node = kapvik_recording.recorder_node:main',
            'replay_node = kapvik_recording.replay_node:main',
        ],
    },
)
