# Case study 2 of the paper (Section VIII, "Scaling marketplace interactions with the size of
# the fleet"): teams of 2 to 5 robots (and on to 12) mapping and trading around ST-ANNES.
# examples/case-study-2.sh runs this file once per team size, replacing `robots`.
name: scaling
world: {seed: 1}
streets: [ST-ANNES]
robots: 2
rounds: 4
logs:
  spacing: 2.0
  frames: 40
arms: [all, bandit-explore, bandit-explore-exploit]
assignment: fixed
choice: memory
trials: 5
seed: 2
