name: wire_lift_forward
description: Thin rod (0.24 m x 8 mm), vise at one end, the other end lifted 4 cm and moved 2 cm forward (paper 7.2.1).
object: {kind: wire}
camera: {stride: 4}
goal: {translation: [[-0.02, 0.0, 0.04]]}
duration: 25.0
# Pulled back and lifted, the rod buckles sideways (2.6 cm in the goal): region means drive the
# grasp along the buckle (30 mm CD after 25 s), the modal law does not (docs/DECISIONS.md).
servo: {controller.region_count: 0}
