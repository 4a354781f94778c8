# Case study 4, reduced (a few minutes on two cores): five rounds of 40 frames, one trial.
name: trust-reduced
world: {seed: 1}
streets: [RHODES]
robots: 5
rounds: 5
logs:
  spacing: 2.0
  frames: 40
  conditions: [day, dawn, dusk, overcast, sun]
arms: [ebn, bandit-exploit, bandit-explore-exploit]
assignment: fixed
choice: memory
exploit: best-mean
epsilon: 0.2
change: {robot: robot5, round: 2, condition: change}
trials: 1
seed: 4
