# Case study 3, reduced (a few minutes on two cores): three rounds of 40 frames, one trial.
name: resources-reduced
world: {seed: 1}
streets: [BLACKHALL]
robots: 4
rounds: 3
logs:
  spacing: 2.0
  frames: 40
arms: [ebn, all, bandit-explore, bandit-explore-exploit]
assignment: fixed
choice: memory
trials: 1
seed: 3
