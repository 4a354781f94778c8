# Case study 6 of the paper (Section VIII, "Managing a useful shopping list"): four robots
# mapping the street by the MATERIALS building, buying by product: the CURRENT product only,
# a WINDOW of adjacent products around it, or what the favourite seller RECOMMENDs besides.
# examples/case-study-6.sh runs this file once per shopping list, replacing `shopping`.
name: shopping
world: {seed: 1}
streets: [MATERIALS]
robots: 4
rounds: 6
logs:
  spacing: 2.0
  frames: 0
arms: [all]
assignment: fixed
choice: memory
shopping: current
window: 1
trials: 5
seed: 6
