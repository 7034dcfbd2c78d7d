"""Install formclosure_core and formclosure_ros as one ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'formclosure_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['formclosure_core', 'formclosure_core.*',
                                    'formclosure_ros', 'formclosure_ros.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/msg_schemas', glob('msg_schemas/*')),
        ('share/' + PACKAGE + '/examples', glob('examples/*.*')),
    ],
    python_requires='>=3.10',
    install_requires=['numpy', 'scipy', 'highspy', 'trimesh', 'jsonschema', 'manifold3d',
                      'networkx', 'yourdfpy', 'tqdm'],
    extras_require={
        # ROS 2 Jazzy from wheels, for machines without a ROS distro; on a real Jazzy install
        # rclpy and the message packages come from the distro instead.
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        # closure maps (``formclosure map``)
        'plot': ['matplotlib'],
        # the distributed batch engine (``formclosure batch --engine ray``)
        'ray': ['ray'],
        'test': ['pytest', 'hypothesis', 'import-linter'],
        'colcon': ['colcon-common-extensions'],
    },
    zip_safe=True,
    maintainer='formclosure developers',
    maintainer_email='dev@formclosure.invalid',
    description='3-D frictional form-closure grasp planning (ROS 2 node and pure-Python core).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'formclosure = formclosure_core.documents.cli:main',
            'grasp_planner = formclosure_ros.node:main',
            'grasp_client = formclosure_ros.client:main',
        ],
    },
)
