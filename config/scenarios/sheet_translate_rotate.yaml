name: sheet_translate_rotate
description: Sheet end moved 2 cm right, 1.5 cm up and turned 0.25 rad about the vertical; rotation is commanded (paper 7.3.7).
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.02, 0.015]], rotation_rpy: [[0.0, 0.0, 0.25]]}
servo: {controller.rotation: true}
duration: 30.0
