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
    description='H-infinity and switched-integral controllers, reference profiles, offline simulation, metrics and the robustness study, and their ROS nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hinf = aeropend_control.nodes.hinf_node:main',
            'switched = aeropend_control.nodes.switched_node:main',
            'selector = aeropend_control.nodes.selector_node:main',
            'reference = aeropend_control.nodes.reference_node:main',
            'graph = aeropend_control.nodes.graph_node:main',
        ],
    },
)
