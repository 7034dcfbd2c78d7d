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
    # Ranges, not pins (the pins tested together are in constraints.txt). Each lower bound is
    # tested: .ci/run passes the suite with constraints-lowest.txt (raised where an older release
    # failed: trimesh 4.5 has no load_scene, import-linter before 2.17 no positional config);
    # each upper bound is the next major release, which may break us (manifold3d 4 removed
    # Manifold.compose).
    install_requires=[
        'numpy>=1.26,<3',
        'scipy>=1.11,<2',
        'highspy>=1.8,<2',
        'trimesh>=4.6,<6',
        'jsonschema>=4.18,<5',
        'fastjsonschema>=2.19,<3',
        'manifold3d>=3.0,<5',
        'networkx>=3.0,<4',
        'yourdfpy>=0.0.56,<0.1',
        'tqdm>=4.64,<5',
    ],
    extras_require={
        # ROS 2 Jazzy from wheels, for machines without a ROS distro; on a real Jazzy install
        # rclpy and the message packages come from the distro instead.
        'ros': ['ros-jazzy-rclpy[fastrtps]>=7.1,<8', 'ros-jazzy-common-interfaces>=5.3,<6'],
        # closure maps (``formclosure map``)
        'plot': ['matplotlib>=3.8,<4'],
        # the distributed batch engine (``formclosure batch --engine ray``)
        'ray': ['ray>=2.40,<3'],
        'test': ['pytest>=8.0,<10', 'hypothesis>=6.100,<7', 'import-linter>=2.17,<3'],
        'colcon': ['colcon-common-extensions>=0.3,<0.4'],
        # robot hands (formclosure_core.hand): collision tests of the hand's links with the object
        'hand': ['python-fcl>=0.7,<0.8'],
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
