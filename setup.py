from glob import glob

from setuptools import find_packages, setup

package_name = 'hmppi_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/robots', glob('config/robots/*.yaml')),
        ('share/' + package_name + '/tasks', glob('tasks/*.yaml')),
        ('share/' + package_name + '/urdf', glob('urdf/*')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest', 'pytest-timeout']},
    zip_safe=True,
    maintainer='hmppi_ros maintainers',
    maintainer_email='maintainers@hmppi-ros.invalid',
    description='Hierarchical MPPI (STORM planner + Energy-MPPI controller) for a Franka Panda.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hmppi_sim = hmppi_ros.ros.sim_node:main',
            'hmppi_planner = hmppi_ros.ros.planner_node:main',
            'hmppi_controller = hmppi_ros.ros.controller_node:main',
            'hmppi = hmppi_ros.tools.cli:main',
        ],
    },
)
