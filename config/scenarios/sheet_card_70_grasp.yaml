name: sheet_card_70_grasp
description: sheet_pull_right with a card hiding about 70% of the sheet on the gripper side from 4 s to 8 s.
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.03, 0.02]]}
events: [{kind: occluder, start: 4.0, end: 8.0, center: [0.0176, -0.0133, 0.12], size: [0.2, 0.0821]}]
duration: 20.0
