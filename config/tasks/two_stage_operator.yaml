# A two-stage task on a real cell, an operator in the loop (the paper's 7.3.5 and 7.3.6):
#   ros2 run modal_servo task_runner
#   ros2 action send_goal --feedback /task_runner/run_task modal_servo_interfaces/action/RunTask \
#     "{task: two_stage_operator}"
# and, when a stage asks for it (its feedback and the log say so), after regrasping:
#   ros2 service call /task_runner/regrasped std_srvs/srv/Trigger
name: two_stage_operator
description: >-
  Stage 1 servoes to a goal shape shown by hand and captured; stage 2, after the operator has
  clamped the shaped end and moved the gripper, to a goal recorded earlier as a file.
stages:
  - name: shown
    description: >-
      shape the object by hand into the goal, hold it still (it is captured), return it to
      its start and grasp it with the end effector
    goal: {capture: true}
    regrasp: operator
    tolerance: 0.003  # m: done once the seen cloud is within 3 mm, or when the law converges
    timeout: 60.0
  - name: recorded
    description: clamp the end just shaped; grasp the other end, 10 cm from the flange
    regrasp: operator
    parameters: {frames.grasp_offset: [0.0, 0.0, 0.10]}
    goal: {file: stage2_goal.ply}  # under goal.store
    timeout: 60.0
