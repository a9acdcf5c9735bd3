# Generated from config/kapvik.yaml by `make moveit`. Do not edit by hand: edit the YAML and run `make moveit` again; tests/test_moveit_config.py fails when this copy is stale.
# MoveIt sends its trajectories to /arm_controller/follow_joint_trajectory (control_msgs/action/FollowJointTrajectory).
moveit_controller_manager: moveit_simple_controller_manager/MoveItSimpleControllerManager
moveit_simple_controller_manager:
  controller_names:
  - arm_controller
  arm_controller:
    type: FollowJointTrajectory
    action_ns: follow_joint_trajectory
    default: true
    joints:
    - azimuth_joint
    - shoulder_joint
    - elbow_joint
    - wrist_joint
