name: block_push_down_right
description: Soft tissue block (80 x 60 x 40 mm) resting on its base; a point on the top face pushed 10 mm down and 10 mm right (paper 7.2.4). The camera looks at the block from a corner, so that the lateral shear shows on a side face (seen from straight above it does not, and the servo stalls 8.7 mm from the goal).
object: {kind: block}
camera: {stride: 8, position: [0.25, -0.25, 0.30]}
goal: {translation: [[0.0, -0.01, -0.01]]}
duration: 25.0
