# Task suite: named variants of the registered stacking envs, for protocols to run
# (`suite: tasks/stacking.yaml`, then the variant names under `tasks:`). The registered
# tasks simple_stack, deep_stack and clear_stack are always valid as they are.
# Layout and precedence: nesy_maniskill/tasks/suite.py.
name: stacking
description: >
  The paper's extra YCB table task and scene-size variants of the three stacking tasks.
tasks:
  complex_stack:
    env: simple_stack
    num_objects: 5
    goal_template: "On(A,B), On(C,D)"
    description: the paper's Complex Stack, two separate pairs over exactly five YCB objects
  simple_stack_crowded:
    env: simple_stack
    num_objects: [8, 10]
    description: Simple Stack's goal on crowded tables (more occlusion, less room for the hand)
  deep_stack_crowded:
    env: deep_stack
    num_objects: [8, 10]
    description: Deep Stack's goal on crowded tables
