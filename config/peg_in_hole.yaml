# 2-D peg-in-hole (paper Section 5, Fig. 9): workspace 64 x 30 units, peg 8 long x 4 wide, hole
# 4 wide plus a 0.2-unit clearance (the paper's is zero: see README), eight directions at
# constant speed, the peg placed at random at the start of each trial.
tdavq_sim:
  ros__parameters:
    world: peg_in_hole
    unit: 0.005                # metres per unit: a 20 x 40 mm peg
    workspace: [64.0, 30.0]
    peg_size: [4.0, 8.0]       # width, length
    hole_width: 4.0
    clearance: 0.2
    hole_x: 32.0
    hole_depth: 8.0
    hole_chamfer: 1.0
    insert_depth: 4.0          # inserted once the tip is this deep in the hole
    peg_start: [2.0, 2.0, 62.0, 22.0]  # region of the peg's tip at reset
    step: 1.0                  # units per action (constant speed: step / dt)
    dt: 0.01                   # s per physics step, one per action
    max_force: 20.0            # N: the arm's push when blocked
    friction: 0.01             # Coulomb coefficient (what every run until 2026-12 had in effect:
                               # 0.1 was squared by PyBullet's product of the two bodies' values)
    max_steps: 600

tdavq_planner:
  ros__parameters:
    task:
      kind: peg
      unit: 0.005
      step: 1.0
      insert_depth: 4.0
      goal_reward: 1.0
      bump_penalty: -0.5
      step_reward: 0.0
      force_scale: 5.0           # N per metric unit of Fx, Fy
      torque_scale: 0.1          # N m per metric unit of Mz
      workspace: [0.0, -8.0, 64.0, 30.0]  # tip positions (units), down to the hole's bottom
      workspace_margin: 1.0
      max_force: 100.0           # N: 5x the arm's push (contacts measured at most 20 N)
      max_torque: 4.0            # N m: 5x the largest measured contact moment (0.78)
    learner:
      kind: tdavq
      chi: 0.4
      delta: 1.5
      rho: 0.01
      alpha: 0.2
      gamma: 0.95
      lam: 0.8
      epsilon_start: 1.0
      epsilon_end: 0.02
      epsilon_decay_trials: 8000
    grid:                        # fixed grid: 1-unit position cells x 2 bins per force axis
      low: [0.0, -0.04, -40.0, -40.0, -2.0]
      high: [0.32, 0.15, 40.0, 40.0, 2.0]
      cell: [0.005, 0.005, 40.0, 40.0, 2.0]
    run:
      trials: 10000
      max_steps: 600
      merge_every: 0
