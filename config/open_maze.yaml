# Open maze (paper Fig. 5): state (x, y), four compass actions of one unit, goal in a corner.
# One file for both nodes (ROS 2 parameter format); the headless runner reads the same file.
tdavq_sim:
  ros__parameters:
    world: open_maze
    unit: 0.5                  # metres per maze unit (a Nomad 200 is about 0.5 m across)
    size: [12.0, 10.0]         # width, height (units); outer walls are added around
    walls: [4.0, 0.0, 5.0, 6.0,    # x0, y0, x1, y1 per wall (units)
            8.0, 4.0, 9.0, 10.0]
    goal: [10.0, 8.0, 12.0, 10.0]
    start: [0.0, 0.0, 12.0, 10.0]  # starts: free lattice points (cell centres) in this region
    robot_radius: 0.25
    step: 1.0
    n_beams: 16
    beam_range: 10.0
    max_steps: 500

tdavq_planner:
  ros__parameters:
    task:
      kind: maze
      unit: 0.5
      step: 1.0
      goal: [10.0, 8.0, 12.0, 10.0]
      goal_reward: 1.0
      bump_penalty: -0.5
      step_reward: 0.0
      workspace: [0.0, 0.0, 12.0, 10.0]  # the map (units): poses beyond it are glitches
      workspace_margin: 1.0
    learner:
      kind: tdavq
      chi: 0.4
      delta: 1.5
      rho: 0.01
      alpha: 0.2
      gamma: 0.95
      lam: 0.8
      epsilon_start: 1.0
      epsilon_end: 0.05
      epsilon_decay_trials: 800
    grid:
      low: [0.0, 0.0]
      high: [6.0, 5.0]
      cell: [0.5, 0.5]
    run:
      trials: 1000
      max_steps: 500
      merge_every: 0
