// Randomised commutation verification (Section IV-G of the paper): robots record toy patches
// and trade wholesale after every foray; every trial must converge, and under Γ∪ the node count
// at basin k has mean k·Σμ_i and variance k·Σσ_i².
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "xmap/merge/merge.h"

namespace xmap {

struct ConvergenceOptions {
  size_t robots = 2, forays = 9, trials = 100;
  std::vector<double> mu{10}, sigma{2};  // per robot; one value applies to every robot
  uint64_t seed = 1;
  MergePolicy policy = MergePolicy::union_;
  std::string scratch;  // an empty directory the simulation may fill and leave for the caller
};

struct Basin {
  size_t k = 0;
  double mean = 0, variance = 0;                       // live nodes at basin k, over trials
  double predicted_mean = 0, predicted_variance = 0;   // k·Σμ_i, k·Σσ_i²
};

struct ConvergenceReport {
  size_t trials = 0, converged = 0;  // trials in which every robot held one state at every basin
  std::vector<Basin> basins;
  std::string first_failure;  // a description of the first divergence, if any
};

// Runs the trials in scratch repositories (robots as branches of one object store, writes not
// fsynced), deterministically from the seed. Patch sizes are N(μ_i, σ_i²) rounded, at least 0.
Result<ConvergenceReport> simulate_convergence(const ConvergenceOptions& options);

}  // namespace xmap
