name: sheet_pull_right
description: Silicone sheet (0.16 x 0.12 x 0.01 m), vise on one edge, pulled 3 cm to the right and lifted 2 cm (paper 7.2.2).
object: {kind: sheet}
camera: {stride: 14, depth_noise: 0.001, dropout: 0.1}
goal: {translation: [[0.0, -0.03, 0.02]]}
duration: 25.0
