name: sheet_two_stage
description: >-
  Two stages on one sheet (paper 7.3.5). First the free edge is pulled 3 cm to the right and
  lifted 2 cm; then that edge is fixed where it is, the gripper takes the middle of the sheet and
  lifts it 1.5 cm into an arch. New grasp, new boundary condition, the same graph, the servo
  started again on the second goal.
object: {kind: sheet}
camera: {stride: 14, depth_noise: 0.001, dropout: 0.1}
goal: {translation: [[0.0, -0.03, 0.02]]}
duration: 14.0
stages:
  - description: the pulled edge fixed where it is; the middle of the sheet lifted 1.5 cm
    grasp_at: [[0.0, 0.0, 0.5]]
    fix_grasped: true
    goal: {translation: [[0.0, 0.0, 0.015]]}
    duration: 14.0
