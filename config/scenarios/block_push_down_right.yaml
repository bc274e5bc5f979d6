name: block_push_down_right
description: Soft tissue block (80 x 60 x 40 mm) resting on its base; a point on the top face pushed 10 mm down and 10 mm right (paper 7.2.4).
object: {kind: block}
camera: {stride: 8}
goal: {translation: [[0.0, -0.01, -0.01]]}
duration: 25.0
