from setuptools import find_packages, setup

package_name = 'aeropend_msgs_util'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='aeropend developers',
    maintainer_email='aeropend@example.org',
    description=(
        'Recorder, live Foxglove bridge, bag reader, QoS profiles and message helpers '
        'shared by the aeropend nodes.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = aeropend_msgs_util.executables:recorder',
            'replay = aeropend_msgs_util.executables:replay',
            'bridge = aeropend_msgs_util.executables:bridge',
        ],
    },
)
