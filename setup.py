# Copyright 2026 The biped_control Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Setup script of the biped_control ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'biped_control'

# Console entry points: `ros2 run biped_control <name>` runs lib/biped_control/<name>.
ENTRY_POINTS = [
    'synthesize_gait = biped_control.synthesis.synthesize:main',
    'function_generator = biped_control.nodes.function_generator:main',
    'load_feedforward = biped_control.nodes.load_feedforward:main',
    'joint_servo = biped_control.nodes.joint_servo:main',
    'plant_simulator = biped_control.nodes.plant_simulator:main',
    'transducer_feedback = biped_control.nodes.transducer_feedback:main',
    'compensator = biped_control.nodes.compensator:main',
    'stability_monitor = biped_control.nodes.stability_monitor:main',
    'synergy_replanner = biped_control.nodes.synergy_replanner:main',
    'launch_graph = biped_control.run.launch_graph:main',
    # the scenario and recorder of launch_graph as one process, for launch/graph.launch.py
    'graph_scenario = biped_control.nodes.scenario:main',
]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.csv', 'data/*.md']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='biped_control maintainers',
    maintainer_email='biped-control@example.org',
    description='ZMP-based biped control computer of Vukobratovic & Stepanenko (1972).',
    license='Apache-2.0',
    entry_points={'console_scripts': ENTRY_POINTS},
)
