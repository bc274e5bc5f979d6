name: liver_3point
description: Liver-like volumetric blob (the paper's simulation object) with 3 grasp point(s), fixed on its back underside.
object: {kind: liver, grasp_count: 3}
camera: {stride: 10}
goal: {translation: [[0.0, -0.015, 0.02], [0.01, -0.01, 0.015], [0.0, -0.02, 0.0]]}
duration: 60.0
# The paper's law stalls 4.2 mm short with three grasp points (docs/DECISIONS.md, "Known limits"):
# refine with a probed Jacobian, on sharper features that see the weakest grasp motion 6x better.
servo: {controller.law: local_jacobian, propagation.c: 0.5, graph.num_modes: 40}
