name: liver_1point
description: Liver-like volumetric blob (the paper's simulation object) with 1 grasp point(s), fixed on its back underside.
object: {kind: liver, grasp_count: 1}
camera: {stride: 10}
goal: {translation: [[0.0, -0.015, 0.02]]}
duration: 25.0
