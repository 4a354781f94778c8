# Case study 6, reduced (a few minutes on two cores): three rounds of 50 frames, one trial.
name: shopping-reduced
world: {seed: 1}
streets: [MATERIALS]
robots: 4
rounds: 3
logs:
  spacing: 2.0
  frames: 50
arms: [all]
assignment: fixed
choice: memory
shopping: current
window: 1
trials: 1
seed: 6
