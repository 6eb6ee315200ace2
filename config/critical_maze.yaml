# Critical-region maze (paper Fig. 6, Section 4.1): start line at the bottom, goal line at the
# top, a barrier with a one-unit opening between them. A grid at the opening's width has
# 50 x 30 = 1500 cells; the shortest start-to-goal path is 59 actions (paper: about 60).
tdavq_sim:
  ros__parameters:
    world: critical_maze
    unit: 0.5
    size: [50.0, 30.0]
    barrier_y: 14.0
    barrier_thickness: 1.0
    opening: [40.0, 41.0]
    start: [1.0, 0.0, 11.0, 1.0]    # the start line
    goal: [0.0, 29.0, 50.0, 30.0]   # the goal line
    robot_radius: 0.25
    step: 1.0
    n_beams: 16
    beam_range: 10.0
    max_steps: 1000

tdavq_planner:
  ros__parameters:
    task:
      kind: maze
      unit: 0.5
      step: 1.0
      goal: [0.0, 29.0, 50.0, 30.0]
      goal_reward: 1.0
      bump_penalty: -0.5
      step_reward: 0.0
      workspace: [0.0, 0.0, 50.0, 30.0]  # the map (units): poses beyond it are glitches
      workspace_margin: 1.0
    learner:
      kind: tdavq
      chi: 0.4
      delta: 1.5
      rho: 0.2
      alpha: 0.2
      gamma: 0.95
      lam: 0.8
      epsilon_start: 1.0
      epsilon_end: 0.05
      epsilon_decay_trials: 4000
    grid:                       # the uniform grid at the opening's width (1 unit = 0.5 m)
      low: [0.0, 0.0]
      high: [25.0, 15.0]
      cell: [0.5, 0.5]
    run:
      trials: 5000
      max_steps: 1000
      merge_every: 500
