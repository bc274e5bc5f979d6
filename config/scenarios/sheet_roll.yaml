name: sheet_roll
description: Sheet (0.16 x 0.12 x 0.01 m) held across its whole free end (a 12 cm x 1.4 cm patch), turned 25 degrees about its long axis and lifted 2 cm, so that the turn twists it; rotation is commanded (paper 7.3.7). Seen from above and to the side.
object: {kind: sheet, grasp_width: 0.12, grasp_depth: 0.014}
camera: {stride: 12, position: [0.05, -0.25, 0.40]}
goal: {translation: [[0.0, 0.0, 0.02]], rotation_rpy: [[0.436, 0.0, 0.0]]}
servo: {controller.rotation: true}
duration: 30.0
