name: sheet_card_50_grasp
description: sheet_pull_right with a card hiding about 50% of the sheet on the gripper side from 4 s to 8 s.
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.03, 0.02]]}
events: [{kind: occluder, start: 4.0, end: 8.0, center: [0.0293, -0.0133, 0.12], size: [0.2, 0.0587]}]
duration: 20.0
