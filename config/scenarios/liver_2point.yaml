name: liver_2point
description: Liver-like volumetric blob (the paper's simulation object) with 2 grasp point(s), fixed on its back underside.
object: {kind: liver, grasp_count: 2}
camera: {stride: 10}
goal: {translation: [[0.0, -0.015, 0.02], [0.01, -0.01, 0.015]]}
duration: 25.0
