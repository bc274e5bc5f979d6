name: sheet_released_end
description: >-
  The sheet's clamped edge lets go mid-run (paper 7.3.4, the ribbon tucked into the vise and
  pulled out). The goal was made with the edge clamped, pulled 3 cm to the right and lifted 2 cm;
  4 s into the servo the vise releases the edge and the sheet hangs flat from the gripper alone.
  The goal's bend is then out of reach: the servo has to end close to it without running away,
  and only a tilt of the gripper brings a flat sheet close to a bent one, so rotation is on.
object: {kind: sheet}
camera: {stride: 14, depth_noise: 0.001, dropout: 0.1}
goal: {translation: [[0.0, -0.03, 0.02]]}
events:
  - {kind: release, start: 4.0, end: .inf, center: [-0.08, 0.0, 0.0], radius: 0.08}
servo: {controller.rotation: true}
reachable: false
duration: 20.0
