# Case study 5, reduced (a few minutes on two cores): three rounds of 40 frames, one trial.
name: valuing-reduced
world: {seed: 1}
streets: [OBSERVATORY]
robots: 3
rounds: 3
logs:
  spacing: 2.0
  frames: 40
arms: [all]
assignment: fixed
choice: inliers
trials: 1
seed: 5
