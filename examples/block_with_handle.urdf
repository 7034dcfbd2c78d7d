<?xml version="1.0"?>
<!-- A URDF object: one link whose collision geometry is a mesh (examples/cube.obj scaled to
     [-0.5, 0.5]^3) and a box (a handle on top, overlapping the block by 0.05). The planner unites
     them into one rigid body; its visual geometry plays no part. -->
<robot name="block_with_handle">
  <link name="block">
    <visual>
      <geometry><mesh filename="cube.obj" scale="0.5 0.5 0.5"/></geometry>
    </visual>
    <collision name="body">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="cube.obj" scale="0.5 0.5 0.5"/></geometry>
    </collision>
    <collision name="handle">
      <origin xyz="0 0 0.75" rpy="0 0 0"/>
      <geometry><box size="0.2 0.4 0.6"/></geometry>
    </collision>
  </link>
</robot>
