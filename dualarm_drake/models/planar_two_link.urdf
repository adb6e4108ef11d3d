<?xml version="1.0"?>
<!-- A planar arm of two revolute joints about z, as a user's own model
     file: revolute_ramp's arm (links of 0.5 and 0.45 m, 1.5 and 1.0 kg,
     thin rods). scenario/shipped/revolute_urdf.yaml welds two of it to the
     world with ModelDirectives; the fingertip sphere's centre is the frame
     of link "tip", at the end of link 2. The controller adds the sphere.
     Its joints' <limit> gives no effort: Drake reads that as unlimited
     (an effort="..." would bound the plant's actuators and the load
     distributor's joint forces alike). -->
<robot name="planar_two_link">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="1.5"/>
      <!-- izz = m L^2 / 12 -->
      <inertia ixx="0.015625" ixy="0" ixz="0" iyy="0.015625" iyz="0" izz="0.03125"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.03 0.03"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.225 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0084375" ixy="0" ixz="0" iyy="0.0084375" iyz="0" izz="0.016875"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0"/>
      <geometry><box size="0.45 0.03 0.03"/></geometry>
    </visual>
  </link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="100"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="100"/>
  </joint>
  <joint name="tip_weld" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.45 0 0"/>
  </joint>
  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"/>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_motor"/>
  </transmission>
</robot>
