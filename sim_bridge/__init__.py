"""PyBullet worlds (open maze, critical-region maze, 2-D peg-in-hole) and the sim node."""
