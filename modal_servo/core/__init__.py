"""
The servo's core: numpy and scipy only, no ROS.

Four rooms, imports running one way (runtime -> control -> model -> params):
- params: every parameter's default, range and description, and the files that hold them;
- model: the modal graph, its features, frames and the shape metrics;
- control: the control laws, the feature-noise estimate, the measurement gate, the position
  features;
- runtime: ShapeServo (one tick: checks, limits, the law), the session a node wraps, the status,
  staged tasks, the baseline laws.
perception (the segmenter of a raw camera cloud) stands alone.
"""
