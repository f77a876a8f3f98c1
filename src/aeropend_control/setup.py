from setuptools import find_packages, setup

package_name = 'aeropend_control'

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
        'H-infinity and switched-integral controllers, reference profiles, offline '
        'simulation, metrics and the robustness study, and their ROS nodes.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hinf = aeropend_control.executables:hinf',
            'switched = aeropend_control.executables:switched',
            'selector = aeropend_control.executables:selector',
            'reference = aeropend_control.executables:reference',
            'graph = aeropend_control.executables:graph',
        ],
    },
)
