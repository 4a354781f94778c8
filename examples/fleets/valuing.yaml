# Case study 5 of the paper (Section VIII, "Valuing data in the market"): three robots on
# OBSERVATORY, one fleet run per value metric gamma (xmap init --choice): VO inliers, appearance
# match score, or memory (visits). examples/case-study-5.sh replaces `choice`.
name: valuing
world: {seed: 1}
streets: [OBSERVATORY]
robots: 3
rounds: 5
logs:
  spacing: 2.0
  frames: 0
arms: [all]
assignment: fixed
choice: inliers
trials: 5
seed: 5
