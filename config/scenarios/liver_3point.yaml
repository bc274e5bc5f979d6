name: liver_3point
description: Liver-like volumetric blob (the paper's simulation object) with 3 grasp point(s), fixed on its back underside.
object: {kind: liver, grasp_count: 3}
camera: {stride: 10}
goal: {translation: [[0.0, -0.015, 0.02], [0.01, -0.01, 0.015], [0.0, -0.02, 0.0]]}
duration: 25.0
