"""
formclosure_ros: the ROS 2 face of formclosure (plumbing only; the method is in formclosure_core).

Modules: ``node`` (the ``formclosure_planner`` node and the ``grasp_planner`` entry point),
``client`` (``grasp_client``), ``conversions`` (result documents -> messages, pure),
``parameters`` (specifications and validators, pure), ``worker`` (bounded queue, solver threads)
and ``solver_process`` (solver child processes, no rclpy).
"""
