from glob import glob

from setuptools import find_packages, setup

package_name = 'aeropend_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('aeropend_plant/rigs/*.yaml')),
    ],
    package_data={package_name: ['rigs/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='aeropend developers',
    maintainer_email='aeropend@example.org',
    description='Aeropendulum rigs, nonlinear model, identification, plant, motor and viz nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = aeropend_plant.nodes.plant_node:main',
            'motor = aeropend_plant.nodes.motor_node:main',
            'viz = aeropend_plant.nodes.viz_node:main',
        ],
    },
)
