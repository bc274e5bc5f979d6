"""
The simulated cell's physics.

The FEM of the object (fem), the objects (objects), the depth camera (camera), the cell that
moves grasps and renders clouds (cell), what a real cell adds (effects) and synthetic raw scenes
for the segmenter (synthetic).
"""
