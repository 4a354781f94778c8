# Case study 1 of the paper (Section VIII): sharing expertise. Four robots on four streets,
# each round a random permutation of streets over robots, so that a robot arriving on a street
# another has mapped can buy that robot's experience. Trading (ALL) against single-robot EBN.
name: sharing-expertise
world: {seed: 1}
streets: [BEVINGTON, BROAD, ORI, TRINITY]
robots: 4
rounds: 6
logs:
  spacing: 2.0
  frames: 0
arms: [ebn, all]
assignment: permute
choice: memory
trials: 5
seed: 1
