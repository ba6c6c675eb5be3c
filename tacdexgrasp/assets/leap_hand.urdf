<?xml version="1.0"?>
<robot name="leap_hand_tac3d">
  <link name="palm">
    <inertial><origin xyz="-0.054 -0.0325 -0.009" rpy="0 0 0"/><mass value="0.237"/><inertia ixx="3.4343e-04" ixy="0" ixz="0" iyy="2.0200e-04" iyz="0" izz="4.7576e-04"/></inertial>
    <visual><origin xyz="-0.054 -0.0325 -0.009" rpy="0 0 0"/><geometry><box size="0.092 0.125 0.042"/></geometry><material name="palm_mat"><color rgba="0.2 0.2 0.22 1"/></material></visual>
    <collision><origin xyz="-0.054 -0.0325 -0.009" rpy="0 0 0"/><geometry><box size="0.092 0.125 0.042"/></geometry></collision>
  </link>
  <link name="index_mcp">
    <inertial><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><mass value="0.044"/><inertia ixx="7.3333e-06" ixy="0" ixz="0" iyy="2.6547e-06" iyz="0" izz="7.0547e-06"/></inertial>
    <visual><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry><material name="index_mcp_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry></collision>
  </link>
  <link name="index_proximal">
    <inertial><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><mass value="0.032"/><inertia ixx="1.4640e-06" ixy="0" ixz="0" iyy="1.2827e-06" iyz="0" izz="1.5467e-06"/></inertial>
    <visual><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry><material name="index_proximal_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry></collision>
  </link>
  <link name="index_middle">
    <inertial><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><mass value="0.037"/><inertia ixx="5.2201e-06" ixy="0" ixz="0" iyy="1.5201e-06" iyz="0" izz="4.7422e-06"/></inertial>
    <visual><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry><material name="index_middle_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry></collision>
  </link>
  <link name="index_tip">
    <inertial><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><mass value="0.016"/><inertia ixx="5.5573e-06" ixy="0" ixz="0" iyy="6.2400e-07" iyz="0" izz="5.3173e-06"/></inertial>
    <visual><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry><material name="index_tip_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry></collision>
  </link>
  <link name="index_pad">
    <inertial><origin xyz="0 0 -0.003" rpy="0 0 0"/><mass value="0.005"/><inertia ixx="1.8167e-07" ixy="0" ixz="0" iyy="1.8167e-07" iyz="0" izz="3.3333e-07"/></inertial>
    <visual><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry><material name="index_pad_mat"><color rgba="0.85 0.55 0.15 1"/></material></visual>
    <collision><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry></collision>
  </link>
  <link name="middle_mcp">
    <inertial><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><mass value="0.044"/><inertia ixx="7.3333e-06" ixy="0" ixz="0" iyy="2.6547e-06" iyz="0" izz="7.0547e-06"/></inertial>
    <visual><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry><material name="middle_mcp_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry></collision>
  </link>
  <link name="middle_proximal">
    <inertial><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><mass value="0.032"/><inertia ixx="1.4640e-06" ixy="0" ixz="0" iyy="1.2827e-06" iyz="0" izz="1.5467e-06"/></inertial>
    <visual><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry><material name="middle_proximal_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry></collision>
  </link>
  <link name="middle_middle">
    <inertial><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><mass value="0.037"/><inertia ixx="5.2201e-06" ixy="0" ixz="0" iyy="1.5201e-06" iyz="0" izz="4.7422e-06"/></inertial>
    <visual><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry><material name="middle_middle_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry></collision>
  </link>
  <link name="middle_tip">
    <inertial><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><mass value="0.016"/><inertia ixx="5.5573e-06" ixy="0" ixz="0" iyy="6.2400e-07" iyz="0" izz="5.3173e-06"/></inertial>
    <visual><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry><material name="middle_tip_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry></collision>
  </link>
  <link name="middle_pad">
    <inertial><origin xyz="0 0 -0.003" rpy="0 0 0"/><mass value="0.005"/><inertia ixx="1.8167e-07" ixy="0" ixz="0" iyy="1.8167e-07" iyz="0" izz="3.3333e-07"/></inertial>
    <visual><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry><material name="middle_pad_mat"><color rgba="0.85 0.55 0.15 1"/></material></visual>
    <collision><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry></collision>
  </link>
  <link name="ring_mcp">
    <inertial><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><mass value="0.044"/><inertia ixx="7.3333e-06" ixy="0" ixz="0" iyy="2.6547e-06" iyz="0" izz="7.0547e-06"/></inertial>
    <visual><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry><material name="ring_mcp_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.00122 0.0171 0.01536" rpy="0 0 0"/><geometry><box size="0.018 0.04 0.02"/></geometry></collision>
  </link>
  <link name="ring_proximal">
    <inertial><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><mass value="0.032"/><inertia ixx="1.4640e-06" ixy="0" ixz="0" iyy="1.2827e-06" iyz="0" izz="1.5467e-06"/></inertial>
    <visual><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry><material name="ring_proximal_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.007 -0.00086 -0.01148" rpy="0 0 0"/><geometry><box size="0.016 0.018 0.015"/></geometry></collision>
  </link>
  <link name="ring_middle">
    <inertial><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><mass value="0.037"/><inertia ixx="5.2201e-06" ixy="0" ixz="0" iyy="1.5201e-06" iyz="0" izz="4.7422e-06"/></inertial>
    <visual><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry><material name="ring_middle_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00152 -0.0185 0.01516" rpy="0 0 0"/><geometry><box size="0.013 0.037 0.018"/></geometry></collision>
  </link>
  <link name="ring_tip">
    <inertial><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><mass value="0.016"/><inertia ixx="5.5573e-06" ixy="0" ixz="0" iyy="6.2400e-07" iyz="0" izz="5.3173e-06"/></inertial>
    <visual><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry><material name="ring_tip_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00202 -0.0329 0.01496" rpy="0 0 0"/><geometry><box size="0.012 0.062 0.018"/></geometry></collision>
  </link>
  <link name="ring_pad">
    <inertial><origin xyz="0 0 -0.003" rpy="0 0 0"/><mass value="0.005"/><inertia ixx="1.8167e-07" ixy="0" ixz="0" iyy="1.8167e-07" iyz="0" izz="3.3333e-07"/></inertial>
    <visual><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry><material name="ring_pad_mat"><color rgba="0.85 0.55 0.15 1"/></material></visual>
    <collision><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry></collision>
  </link>
  <link name="thumb_base_link">
    <inertial><origin xyz="0.00038 0.00574 -0.0066" rpy="0 0 0"/><mass value="0.032"/><inertia ixx="2.3067e-06" ixy="0" ixz="0" iyy="2.6027e-06" iyz="0" izz="1.8373e-06"/></inertial>
    <visual><origin xyz="0.00038 0.00574 -0.0066" rpy="0 0 0"/><geometry><box size="0.02 0.017 0.024"/></geometry><material name="thumb_base_link_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.00038 0.00574 -0.0066" rpy="0 0 0"/><geometry><box size="0.02 0.017 0.024"/></geometry></collision>
  </link>
  <link name="thumb_proximal">
    <inertial><origin xyz="-0.0005 -0.00028 -0.00894" rpy="0 0 0"/><mass value="0.003"/><inertia ixx="1.6200e-07" ixy="0" ixz="0" iyy="1.3725e-07" iyz="0" izz="1.3725e-07"/></inertial>
    <visual><origin xyz="-0.0005 -0.00028 -0.00894" rpy="0 0 0"/><geometry><box size="0.015 0.018 0.018"/></geometry><material name="thumb_proximal_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.0005 -0.00028 -0.00894" rpy="0 0 0"/><geometry><box size="0.015 0.018 0.018"/></geometry></collision>
  </link>
  <link name="thumb_middle">
    <inertial><origin xyz="-0.0015 0.02394 -0.01478" rpy="0 0 0"/><mass value="0.038"/><inertia ixx="7.7267e-06" ixy="0" ixz="0" iyy="1.5612e-06" iyz="0" izz="7.2358e-06"/></inertial>
    <visual><origin xyz="-0.0015 0.02394 -0.01478" rpy="0 0 0"/><geometry><box size="0.013 0.046 0.018"/></geometry><material name="thumb_middle_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.0015 0.02394 -0.01478" rpy="0 0 0"/><geometry><box size="0.013 0.046 0.018"/></geometry></collision>
  </link>
  <link name="thumb_tip">
    <inertial><origin xyz="0.002 -0.03834 -0.01498" rpy="0 0 0"/><mass value="0.049"/><inertia ixx="2.3683e-05" ixy="0" ixz="0" iyy="1.9110e-06" iyz="0" izz="2.2948e-05"/></inertial>
    <visual><origin xyz="0.002 -0.03834 -0.01498" rpy="0 0 0"/><geometry><box size="0.012 0.074 0.018"/></geometry><material name="thumb_tip_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0.002 -0.03834 -0.01498" rpy="0 0 0"/><geometry><box size="0.012 0.074 0.018"/></geometry></collision>
  </link>
  <link name="thumb_pad">
    <inertial><origin xyz="0 0 -0.003" rpy="0 0 0"/><mass value="0.005"/><inertia ixx="1.8167e-07" ixy="0" ixz="0" iyy="1.8167e-07" iyz="0" izz="3.3333e-07"/></inertial>
    <visual><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry><material name="thumb_pad_mat"><color rgba="0.85 0.55 0.15 1"/></material></visual>
    <collision><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.006"/></geometry></collision>
  </link>
  <joint name="index_mcp_flex" type="revolute">
    <parent link="palm"/><child link="index_mcp"/>
    <origin xyz="-0.0071 0.02306 -0.01872" rpy="1.5708 1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="index_mcp_abd" type="revolute">
    <parent link="index_mcp"/><child link="index_proximal"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/><axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="index_pip" type="revolute">
    <parent link="index_proximal"/><child link="index_middle"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="index_dip" type="revolute">
    <parent link="index_middle"/><child link="index_tip"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="index_pad_mount" type="fixed">
    <parent link="index_tip"/><child link="index_pad"/>
    <origin xyz="-0.01 -0.055 0.015" rpy="1.5708 0 -1.5708"/>
  </joint>
  <joint name="middle_mcp_flex" type="revolute">
    <parent link="palm"/><child link="middle_mcp"/>
    <origin xyz="-0.0071 -0.02239 -0.01872" rpy="1.5708 1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="middle_mcp_abd" type="revolute">
    <parent link="middle_mcp"/><child link="middle_proximal"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/><axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="middle_pip" type="revolute">
    <parent link="middle_proximal"/><child link="middle_middle"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="middle_dip" type="revolute">
    <parent link="middle_middle"/><child link="middle_tip"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="middle_pad_mount" type="fixed">
    <parent link="middle_tip"/><child link="middle_pad"/>
    <origin xyz="-0.01 -0.055 0.015" rpy="1.5708 0 -1.5708"/>
  </joint>
  <joint name="ring_mcp_flex" type="revolute">
    <parent link="palm"/><child link="ring_mcp"/>
    <origin xyz="-0.0071 -0.06784 -0.01872" rpy="1.5708 1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="ring_mcp_abd" type="revolute">
    <parent link="ring_mcp"/><child link="ring_proximal"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/><axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="ring_pip" type="revolute">
    <parent link="ring_proximal"/><child link="ring_middle"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="ring_dip" type="revolute">
    <parent link="ring_middle"/><child link="ring_tip"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="ring_pad_mount" type="fixed">
    <parent link="ring_tip"/><child link="ring_pad"/>
    <origin xyz="-0.01 -0.055 0.015" rpy="1.5708 0 -1.5708"/>
  </joint>
  <joint name="thumb_base" type="revolute">
    <parent link="palm"/><child link="thumb_base_link"/>
    <origin xyz="-0.0694 -0.00124 -0.02162" rpy="0 1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.349" upper="2.094" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="thumb_mcp" type="revolute">
    <parent link="thumb_base_link"/><child link="thumb_proximal"/>
    <origin xyz="0 0.0143 -0.013" rpy="1.5708 -1.5708 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.47" upper="2.443" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="thumb_pip" type="revolute">
    <parent link="thumb_proximal"/><child link="thumb_middle"/>
    <origin xyz="0 0.0145 -0.017" rpy="-1.5708 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-1.2" upper="1.9" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="thumb_dip" type="revolute">
    <parent link="thumb_middle"/><child link="thumb_tip"/>
    <origin xyz="0 0.0466 0.0002" rpy="0 0 3.14159"/><axis xyz="0 0 -1"/>
    <limit lower="-1.34" upper="1.88" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="thumb_pad_mount" type="fixed">
    <parent link="thumb_tip"/><child link="thumb_pad"/>
    <origin xyz="-0.01 -0.067 -0.015" rpy="1.5708 0 -1.5708"/>
  </joint>
</robot>
