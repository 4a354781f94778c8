# Case study 2, reduced (a few minutes on two cores): two rounds of 20 frames, one trial.
name: scaling-reduced
world: {seed: 1}
streets: [ST-ANNES]
robots: 2
rounds: 2
logs:
  spacing: 2.0
  frames: 20
arms: [all, bandit-explore-exploit]
assignment: fixed
choice: memory
trials: 1
seed: 2
