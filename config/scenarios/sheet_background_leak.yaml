name: sheet_background_leak
description: sheet_pull_right while, from 5 s to 8 s, 40 background points (a tool, a hand) leak into the segmented cloud 6 cm beside the sheet.
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.03, 0.02]]}
events: [{kind: leak, start: 5.0, end: 8.0, center: [0.0, 0.12, 0.02], radius: 0.015, count: 40}]
duration: 25.0
