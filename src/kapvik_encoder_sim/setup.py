from setuptools import find_packages, setup

package_name = 'kapvik_encoder_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/encoder_node.params.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('Simulated load-side magnetic encoders of the Kapvik arm: noisy JointState from '
                 'the true state.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'encoder_node = kapvik_encoder_sim.encoder_node:main',
        ],
    },
)
