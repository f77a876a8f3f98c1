from glob import glob

from setuptools import find_packages, setup

package_name = 'aeropend_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', glob('aeropend_bringup/scenarios/*.yaml')),
    ],
    package_data={package_name: ['scenarios/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='aeropend developers',
    maintainer_email='aeropend@example.org',
    description=(
        'Scenarios, the scenario runner, the by-hand graph, bag tools and the aeropend CLI.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'aeropend = aeropend_bringup.executables:aeropend',
        ],
    },
)
