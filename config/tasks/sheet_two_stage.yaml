# The paper's 7.3.5 task in the simulated cell: run sim_cell with scenario:=sheet_two_stage
# (`modal-servo demo --scenario sheet_two_stage` does, and sends this task to task_runner).
name: sheet_two_stage
description: >-
  Pull the sheet's free edge 3 cm to the right and lift it 2 cm; then fix that edge where it is,
  grasp the middle of the sheet and lift it 1.5 cm into an arch.
stages:
  - name: pull
    description: the gripper on the free edge, the opposite edge in the vise
    goal: {topic: true, request: /sim_cell/make_goal}  # sim_cell deforms, records, publishes
    timeout: 40.0
  - name: arch
    description: the pulled edge fixed where it is; the gripper on the middle of the sheet
    regrasp: {service: /sim_cell/next_stage}  # sim_cell changes the hold, publishes the goal
    goal: {topic: true}
    timeout: 40.0
