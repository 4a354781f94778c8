# Case study 1, reduced for the README's main job (about two minutes on two cores): the same
# fleet and streets, four rounds, the first 50 frames (100 m) of each street, two trials.
name: sharing-expertise-reduced
world: {seed: 1}
streets: [BEVINGTON, BROAD, ORI, TRINITY]
robots: 4
rounds: 4
logs:
  spacing: 2.0
  frames: 50
arms: [ebn, all]
assignment: permute
choice: memory
trials: 2
seed: 1
