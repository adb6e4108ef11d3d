<?xml version="1.0"?>
<!-- A user's own planar arm (scenario/examples/own_arm.yaml): two revolute
     joints about z, links of 0.6 m and 0.5 m (1.5 kg and 1.0 kg, thin
     rods: izz = m L^2 / 12 about each link's middle), the fingertip
     sphere's centre at the frame of link "tip", 0.5 m along link 2. The
     limits are read by the plant and by the controller alike: the travel
     and the actuators' effort bound the run and the load distributor, the
     velocity limit the path's joint rates, checked before the run. A URDF
     needs a <transmission> per joint for Drake to give it an actuator. -->
<robot name="two_link_arm">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.3 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0225" ixy="0" ixz="0" iyy="0.0225" iyz="0" izz="0.045"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0"/>
      <geometry><box size="0.6 0.03 0.03"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0104166666666667" ixy="0" ixz="0" iyy="0.0104166666666667" iyz="0"
               izz="0.0208333333333333"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.03 0.03"/></geometry>
    </visual>
  </link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="200" velocity="3"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="200" velocity="3"/>
  </joint>
  <joint name="tip_weld" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.5 0 0"/>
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
