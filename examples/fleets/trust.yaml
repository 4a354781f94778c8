# Case study 4 of the paper (Section VIII, "Exploiting trusted vendors"): five robots north of
# RHODES house. From round 2 robot5 alone drives through a structural change (parked vans,
# scaffolding, swapped posters) and from round 3 every robot does, so robot5's data becomes the
# most useful in mid-run. Pure exploitation of the most trusted seller (BANDIT-EXPLOIT, best
# mean) against occasional exploration (BANDIT-EXPLORE-EXPLOIT, epsilon 0.2).
name: trust
world: {seed: 1}
streets: [RHODES]
robots: 5
rounds: 6
logs:
  spacing: 2.0
  frames: 0
  conditions: [day, dawn, dusk, overcast, sun]
arms: [ebn, bandit-exploit, bandit-explore-exploit]
assignment: fixed
choice: memory
exploit: best-mean
epsilon: 0.2
change: {robot: robot5, round: 2, condition: change}
trials: 5
seed: 4
