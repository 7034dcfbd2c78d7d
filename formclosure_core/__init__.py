"""
formclosure_core: 3-D frictional form-closure grasps of polyhedral objects.

Pure Python (numpy, scipy, trimesh, jsonschema); no ROS import anywhere below this package.
"""
