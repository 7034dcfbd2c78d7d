<robot name="parametric_hand_3x3">
  <!-- written by formclosure_core.hand.parametric.parametric_hand_urdf -->
  <link name="palm">
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><cylinder radius="0.048" length="0.02"/></geometry></collision>
  </link>
  <joint name="finger_0_joint_0" type="revolute">
    <parent link="palm"/><child link="finger_0_link_0"/>
    <origin xyz="0.04 0 0" rpy="0 0 3.14159265"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="finger_0_link_0">
  </link>
  <joint name="finger_0_joint_1" type="revolute">
    <parent link="finger_0_link_0"/><child link="finger_0_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_0_link_1">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_0_joint_2" type="revolute">
    <parent link="finger_0_link_1"/><child link="finger_0_link_2"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_0_link_2">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_0_tip_joint" type="fixed">
    <parent link="finger_0_link_2"/><child link="finger_0_tip"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="finger_0_tip">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <joint name="finger_1_joint_0" type="revolute">
    <parent link="palm"/><child link="finger_1_link_0"/>
    <origin xyz="-0.02 0.0346410162 0" rpy="0 0 5.23598776"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="finger_1_link_0">
  </link>
  <joint name="finger_1_joint_1" type="revolute">
    <parent link="finger_1_link_0"/><child link="finger_1_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_1_link_1">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_1_joint_2" type="revolute">
    <parent link="finger_1_link_1"/><child link="finger_1_link_2"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_1_link_2">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_1_tip_joint" type="fixed">
    <parent link="finger_1_link_2"/><child link="finger_1_tip"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="finger_1_tip">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <joint name="finger_2_joint_0" type="revolute">
    <parent link="palm"/><child link="finger_2_link_0"/>
    <origin xyz="-0.02 -0.0346410162 0" rpy="0 0 7.33038286"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="finger_2_link_0">
  </link>
  <joint name="finger_2_joint_1" type="revolute">
    <parent link="finger_2_link_0"/><child link="finger_2_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_2_link_1">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_2_joint_2" type="revolute">
    <parent link="finger_2_link_1"/><child link="finger_2_link_2"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="finger_2_link_2">
    <collision><origin xyz="0 0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.045"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="finger_2_tip_joint" type="fixed">
    <parent link="finger_2_link_2"/><child link="finger_2_tip"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="finger_2_tip">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
</robot>
