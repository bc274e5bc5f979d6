# MoveIt Servo (Jazzy, moveit_servo 2.10+) settings that pair it with modal_servo's servo_node.
# Merge these into your robot's MoveIt Servo parameters; the robot-specific values are examples.
#
# modal_servo side (its node is named modal_servo, so the two nodes do not collide):
#   ros2 run modal_servo servo_node --ros-args --params-file config/servo.yaml \
#     -p twist_stamped:=true -r twist_cmd:=/servo_node/delta_twist_cmds
# MoveIt Servo starts in joint-jog mode; switch it to twists once it runs:
#   ros2 service call /servo_node/switch_command_type moveit_msgs/srv/ServoCommandType "{command_type: 1}"
servo_node:
  ros__parameters:
    moveit_servo:
      # modal_servo sends the end effector's velocity in m/s and rad/s, not joystick units
      command_in_type: speed_units
      # the topic modal_servo's twist_cmd is remapped to (this is the default)
      cartesian_command_in_topic: ~/delta_twist_cmds
      # modal_servo sends a twist every 1/15 s (controller.rate_hz), zero twists while it holds;
      # the timeout must exceed that period, with room for a late twist or two: 3 periods
      incoming_command_timeout: 0.2
      # modal_servo stamps its TwistStamped with frames.base_frame, the frame MoveIt Servo
      # transforms the command from: make frames.base_frame a frame of the robot's TF tree
      # (usually the planning frame)
      planning_frame: base_link          # = modal_servo frames.base_frame
      ee_frame: tool0                    # yours; modal_servo's ee_pose should be this frame's pose
      move_group_name: ur_manipulator    # yours
      # MoveIt Servo's output goes to a forward controller of ros2_control, e.g.
      command_out_type: std_msgs/Float64MultiArray
      command_out_topic: /forward_position_controller/commands
      publish_period: 0.01
      check_collisions: true
