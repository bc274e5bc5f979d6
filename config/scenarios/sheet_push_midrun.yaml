name: sheet_push_midrun
description: sheet_pull_right with an external probe pressing the sheet 12 mm down for 3 s mid-run (paper 7.3.1).
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.03, 0.02]]}
events: [{kind: push, start: 10.0, end: 13.0, center: [-0.02, 0.0, 0.005], radius: 0.02, displacement: [0.0, 0.0, -0.012]}]
duration: 30.0
