// Choosing trading partners (Sections V-C and V-D of the paper). The buyer sends its sample
// (sampling.h) to every candidate seller; each answers with a tender offer m'_j, its own
// measurement of the sample's value. The buyer then adjudicates the offers against its
// beliefs (beliefs.h), possibly exploring, as a multi-armed bandit with one arm per seller.
// Pure functions of their arguments; randomness only from the caller's Rng.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "xmap/market/beliefs.h"
#include "xmap/rng.h"

namespace xmap {

// How a robot picks whom to trade with.
//   all              every offering seller (the paper's baseline: trade with everyone met)
//   explore          one offering seller uniformly at random
//   exploit          the adjudicated seller (see ExploitRule); a random one when no offering
//                    seller has a belief yet (the first trade)
//   explore_exploit  ε-greedy: explore with probability ε, exploit otherwise
//   central          nobody: the caller trades with its central server instead
enum class Strategy { all, explore, exploit, explore_exploit, central };

// "all", "bandit-explore", "bandit-exploit", "bandit-explore-exploit", "central".
const char* strategy_name(Strategy s);
// The names above in any letter case ("BANDIT-EXPLORE"); nullopt for anything else.
std::optional<Strategy> parse_strategy(std::string_view name);

// The lever an exploiting buyer pulls.
//   tender     Section V-C: the seller whose offer is least perturbed from the buyer's belief,
//              argmin_j |m'_j − E[m_j]|; ties to the larger E[m_j], then the smaller name.
//              It rewards consistency, not value: a seller whose content suddenly improved
//              looks perturbed until exploration has taught the buyer otherwise.
//   best_mean  Section V-D's "best lever": argmax_j E[m_j]; ties to the smaller name.
enum class ExploitRule { tender, best_mean };
// "tender", "best-mean"; parse accepts any letter case.
const char* exploit_rule_name(ExploitRule r);
std::optional<ExploitRule> parse_exploit_rule(std::string_view name);

// A tender offer: m'_j as seller j measured the buyer's sample.
struct Offer {
  std::string seller;
  double value = 0;
  bool operator==(const Offer&) const = default;
};

// The index into `offers` of the winning offer under `rule`, considering only offers from
// sellers the ledger holds a belief about (ledger.beliefs[seller].count > 0) and with a
// finite value. nullopt when there is none. Of two offers from the same seller the earlier
// wins a tie.
std::optional<size_t> adjudicate(std::span<const Offer> offers, const Ledger& ledger, ExploitRule rule);

struct PartnerChoice {
  std::vector<std::string> partners;  // sellers to trade with, sorted by name, no repeats
  bool explored = false;              // chosen at random rather than by belief
  bool operator==(const PartnerChoice&) const = default;
};

// Whom to trade with, given the offers collected (sellers may repeat; duplicates count once).
//
// ε is the probability of EXPLORING, as in the standard ε-greedy rule. The paper's wording
// ("exploiting ... or exploring ... for fractions ε and 1 − ε") swaps the two; read that way a
// small ε would make the robot mostly random, which is not what the experiments describe.
// ε outside [0, 1] is clamped; NaN counts as 0.
//
// Draws: `all` and `central` draw nothing. `explore`, `exploit` and `explore_exploit` draw
// exactly one rng.uniform() per call, whatever the outcome (even with no offers, even when
// exploit has a lever and needs no chance), so a robot's stream position depends only on how
// many choices it made. explore_exploit explores when that draw u < ε; the random seller is
// then floor(u/ε · n) among the n distinct offering sellers in name order, and when
// exploiting without a lever floor((u − ε)/(1 − ε) · n): the one draw serves both purposes,
// conditionally uniform in each branch. explore and exploit use floor(u · n).
PartnerChoice choose_partners(Strategy strategy, std::span<const Offer> offers, const Ledger& ledger,
                              double epsilon, ExploitRule rule, Rng& rng);

}  // namespace xmap
