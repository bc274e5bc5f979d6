name: tube_push_left
description: Silicone tube (0.16 m, 30 mm diameter), vise at one end, the free end pushed 3 cm to the left (paper 7.2.3).
object: {kind: tube}
camera: {stride: 7}
goal: {translation: [[-0.005, 0.03, 0.01]]}
duration: 25.0
