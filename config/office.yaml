# An office of your own: a map_server map as the world (world: map). The map is
# config/maps/office.yaml over office.pgm (drawn by docs/draw_office.py: eight rooms either
# side of a corridor, doors 1 m wide, 0.05 m a pixel, unknown outside). A map's units are its
# metres: goal, start, robot_radius and the lattice step are in map metres. Train it headless
# (`tdavq train office`), then deploy the checkpoint (docs/robot.md, "Your own room").
tdavq_sim:
  ros__parameters:
    world: map
    map: maps/office.yaml        # relative to this file; occupied and unknown cells are walls
    map_unknown: wall
    unit: 1.0                    # a map's units are its metres
    step: 0.5                    # the lattice step (m): one move
    goal: [14.5, 8.5, 19.0, 14.0]   # the top right room (map metres)
    start: [1.0, 1.0, 10.0, 6.5]    # starts: free lattice points of the two bottom left rooms
    robot_radius: 0.125          # m (a TurtleBot3 burger is 0.105)
    n_beams: 16
    beam_range: 3.5
    max_steps: 400

tdavq_planner:
  ros__parameters:
    task:
      kind: maze
      unit: 1.0
      step: 0.5
      goal: [14.5, 8.5, 19.0, 14.0]
      goal_reward: 1.0
      bump_penalty: -0.5
      step_reward: 0.0
      map: maps/office.yaml      # the workspace: the map's extent
      workspace_margin: 0.5
    learner:
      kind: tdavq
      chi: 0.4
      delta: 0.45
      rho: 0.01
      alpha: 0.2
      gamma: 0.97
      lam: 0.8
      epsilon_start: 1.0
      epsilon_end: 0.05
      epsilon_decay_trials: 1500
    run:
      trials: 2000
      max_steps: 400
      merge_every: 0
