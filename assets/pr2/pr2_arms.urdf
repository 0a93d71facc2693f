<?xml version="1.0"?>
<!--
  PR2 two-arm kinematic model, flattened by hand from PR2/pr2_common
  (pr2_description, BSD licence: see LICENSE and ORIGIN.md in this folder).
  Kinematics only: no meshes, no inertials, no visuals, no gripper fingers,
  no head, no sensors, no casters.

  Units: metres, radians, rad/s (velocity), N*m (effort).
  <limit> holds PR2's hard limits; <safety_controller> holds its soft limits.
  Velocity limits are pr2_description's values times VELOCITY_LIMIT_SCALE=0.6.

  The torso lift (a prismatic joint on the real robot, 0..0.33 m) is frozen
  here as a fixed joint at 0.15 m of lift: z = 0.739675 + 0.15 = 0.889675.
-->
<robot name="pr2_arms">
  <link name="base_link"/>

  <!-- real robot: prismatic, origin (-0.05 0 0.739675), axis z, 0..0.33 m; frozen at 0.15 m -->
  <joint name="torso_lift_joint" type="fixed">
    <origin xyz="-0.05 0 0.889675" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
  </joint>
  <link name="torso_lift_link"/>

  <!-- ==================== left arm (reflect=+1) ==================== -->
  <joint name="l_shoulder_pan_joint" type="revolute">
    <origin xyz="0.0 0.188 0.0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="l_shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7146018366025517" upper="2.2853981633974483" effort="30" velocity="2.088"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.5646018366025517" soft_upper_limit="2.1353981633974483"/>
  </joint>
  <link name="l_shoulder_pan_link"/>

  <joint name="l_shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="l_shoulder_pan_link"/>
    <child link="l_shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.3536" soft_upper_limit="1.2963"/>
  </joint>
  <link name="l_shoulder_lift_link"/>

  <joint name="l_upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_shoulder_lift_link"/>
    <child link="l_upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="3.9" effort="30" velocity="3.27"/>
    <safety_controller k_position="100" k_velocity="2" soft_lower_limit="-0.65" soft_upper_limit="3.75"/>
  </joint>
  <link name="l_upper_arm_roll_link"/>

  <joint name="l_upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_upper_arm_roll_link"/>
    <child link="l_upper_arm_link"/>
  </joint>
  <link name="l_upper_arm_link"/>

  <joint name="l_elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="l_upper_arm_link"/>
    <child link="l_elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <safety_controller k_position="100" k_velocity="3" soft_lower_limit="-2.1213" soft_upper_limit="-0.15"/>
  </joint>
  <link name="l_elbow_flex_link"/>

  <joint name="l_forearm_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_elbow_flex_link"/>
    <child link="l_forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <safety_controller k_velocity="1"/>
  </joint>
  <link name="l_forearm_roll_link"/>

  <joint name="l_forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_forearm_roll_link"/>
    <child link="l_forearm_link"/>
  </joint>
  <link name="l_forearm_link"/>

  <joint name="l_wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="l_forearm_link"/>
    <child link="l_wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="0.0" effort="10" velocity="3.078"/>
    <safety_controller k_position="20" k_velocity="4" soft_lower_limit="-2.0" soft_upper_limit="-0.1"/>
  </joint>
  <link name="l_wrist_flex_link"/>

  <joint name="l_wrist_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_wrist_flex_link"/>
    <child link="l_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <safety_controller k_velocity="2"/>
  </joint>
  <link name="l_wrist_roll_link"/>

  <joint name="l_gripper_palm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_palm_link"/>
  </joint>
  <link name="l_gripper_palm_link"/>

  <joint name="l_gripper_tool_joint" type="fixed">
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_tool_frame"/>
  </joint>
  <link name="l_gripper_tool_frame"/>

  <!-- ==================== right arm (reflect=-1) ==================== -->
  <joint name="r_shoulder_pan_joint" type="revolute">
    <origin xyz="0.0 -0.188 0.0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2853981633974483" upper="0.7146018366025517" effort="30" velocity="2.088"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-2.1353981633974483" soft_upper_limit="0.5646018366025517"/>
  </joint>
  <link name="r_shoulder_pan_link"/>

  <joint name="r_shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.3536" soft_upper_limit="1.2963"/>
  </joint>
  <link name="r_shoulder_lift_link"/>

  <joint name="r_upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9" upper="0.8" effort="30" velocity="3.27"/>
    <safety_controller k_position="100" k_velocity="2" soft_lower_limit="-3.75" soft_upper_limit="0.65"/>
  </joint>
  <link name="r_upper_arm_roll_link"/>

  <joint name="r_upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_upper_arm_link"/>
  </joint>
  <link name="r_upper_arm_link"/>

  <joint name="r_elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_link"/>
    <child link="r_elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <safety_controller k_position="100" k_velocity="3" soft_lower_limit="-2.1213" soft_upper_limit="-0.15"/>
  </joint>
  <link name="r_elbow_flex_link"/>

  <joint name="r_forearm_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <safety_controller k_velocity="1"/>
  </joint>
  <link name="r_forearm_roll_link"/>

  <joint name="r_forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_roll_link"/>
    <child link="r_forearm_link"/>
  </joint>
  <link name="r_forearm_link"/>

  <joint name="r_wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_link"/>
    <child link="r_wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="0.0" effort="10" velocity="3.078"/>
    <safety_controller k_position="20" k_velocity="4" soft_lower_limit="-2.0" soft_upper_limit="-0.1"/>
  </joint>
  <link name="r_wrist_flex_link"/>

  <joint name="r_wrist_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <safety_controller k_velocity="2"/>
  </joint>
  <link name="r_wrist_roll_link"/>

  <joint name="r_gripper_palm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_palm_link"/>
  </joint>
  <link name="r_gripper_palm_link"/>

  <joint name="r_gripper_tool_joint" type="fixed">
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_tool_frame"/>
  </joint>
  <link name="r_gripper_tool_frame"/>
</robot>
