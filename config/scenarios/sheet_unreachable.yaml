name: sheet_unreachable
description: Goal recorded while a probe pressed the middle of the sheet 15 mm down; the gripper alone cannot reproduce it. The loop must stay bounded and come to rest.
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.02, 0.01]]}
goal_events: [{kind: push, start: 0.0, end: 1.0, center: [0.0, 0.0, 0.005], radius: 0.02, displacement: [0.0, 0.0, -0.015]}]
reachable: false
duration: 25.0
