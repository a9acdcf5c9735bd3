from setuptools import find_packages, setup

package_name = 'kapvik_common'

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
    zip_safe=False,
    maintainer='Kapvik arm maintainers',
    maintainer_email='maintainers@kapvik-arm.org',
    description=('Node runtime of the Kapvik arm stack: main(), QoS profiles, stamps, '
                 'joint-state conversion, the intra-process bus.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
