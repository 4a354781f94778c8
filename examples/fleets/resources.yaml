# Case study 3 of the paper (Section VIII, "Mitigating resource limitations"): four robots on
# BLACKHALL; what trading costs a robot (map size, bytes received, time downloading) and what
# it buys (drop-outs), for ALL against BANDIT-EXPLORE and the other strategies, and EBN.
name: resources
world: {seed: 1}
streets: [BLACKHALL]
robots: 4
rounds: 6
logs:
  spacing: 2.0
  frames: 0
arms: [ebn, all, bandit-explore, bandit-exploit, bandit-explore-exploit]
assignment: fixed
choice: memory
trials: 5
seed: 3
