"""Run the grasp planner node: ``python -m formclosure_ros [--ros-args ...]``."""

import sys

from formclosure_ros.node import main

sys.exit(main())
