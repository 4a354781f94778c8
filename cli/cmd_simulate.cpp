// xmap simulate convergence: the paper's randomised commutation verification (Section IV-G).
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "common.h"
#include "plot.h"
#include "xmap/merge/simulate.h"

namespace xmap::cli {

Result<MergePolicy> parse_policy(const std::string& s);

namespace {

struct SimulateArgs {
  ConvergenceOptions o;
  std::string policy = "union";
  bool json = false;
  std::string plot;  // --plot FILE: the paper's figure as a PNG
  bool plot_given = false;
};

// The paper's figure of Section IV-G: the node count at each basin k, mean and ±1 sample
// standard deviation over the trials, against the prediction k·Σμ_i ± sqrt(k·Σσ_i²).
Plot convergence_plot(const SimulateArgs& a, const ConvergenceReport& r, double rate) {
  Plot p;
  p.title = fmt::format("xmap simulate convergence: R = {}, K = {}, M = {}, policy {}, seed {}\n"
                        "converged {}/{} ({:.1f}%)",
                        a.o.robots, a.o.forays, r.trials, a.policy, a.o.seed, r.converged, r.trials, rate);
  p.x.label = "convergence basin k";
  p.y.label = "live nodes at basin k";
  p.x.min = 0.5;
  p.x.max = double(a.o.forays) + 0.5;
  p.y.min = 0;
  PlotSeries band{"predicted k·Σμᵢ ± √(k·Σσᵢ²)", PlotKind::band, {}, {}, {}, "#c8d4ec"};
  PlotSeries line{"predicted k·Σμᵢ", PlotKind::lines, {}, {}, {}, "#1f4e9c"};
  PlotSeries seen{fmt::format("mean ± 1σ over {} trials", r.trials), PlotKind::errorbars, {}, {}, {}, "#c0392b"};
  for (const Basin& b : r.basins) {
    double k = double(b.k);
    band.x.push_back(k);
    band.y.push_back(b.predicted_mean);
    band.err.push_back(std::sqrt(b.predicted_variance));
    line.x.push_back(k);
    line.y.push_back(b.predicted_mean);
    seen.x.push_back(k);
    seen.y.push_back(b.mean);
    seen.err.push_back(std::sqrt(b.variance));
  }
  p.series = {band, line, seen};
  return p;
}

int run_convergence(Context& ctx, SimulateArgs& a) {
  XMAP_ASSIGN_OR_REPORT(a.o.policy, parse_policy(a.policy));
  // A missing gnuplot or an unwritable FILE fails before the trials, not after them.
  Gnuplot gnuplot;
  if (a.plot_given) {
    XMAP_ASSIGN_OR_REPORT(gnuplot, find_gnuplot(ctx));
    if (Status s = check_plot_file(a.plot); !s.ok()) return report(ctx, s);
  }
  std::string tmpl = (std::filesystem::temp_directory_path() / "xmap-simulate-XXXXXX").string();
  if (!::mkdtemp(tmpl.data())) return report(ctx, Error(Code::io, "unable to create a scratch directory"));
  a.o.scratch = tmpl;
  auto r = simulate_convergence(a.o);
  std::error_code ec;
  std::filesystem::remove_all(tmpl, ec);
  if (!r.ok()) return report(ctx, r.status());
  double rate = 100.0 * double(r->converged) / double(r->trials);
  if (a.json) {
    nlohmann::json basins = nlohmann::json::array();
    for (const Basin& b : r->basins)
      basins.push_back({{"k", b.k}, {"mean", b.mean}, {"variance", b.variance},
                        {"predicted_mean", b.predicted_mean}, {"predicted_variance", b.predicted_variance}});
    nlohmann::json j = {{"trials", r->trials}, {"robots", a.o.robots}, {"forays", a.o.forays},
                        {"policy", a.policy}, {"seed", a.o.seed}, {"converged", r->converged},
                        {"rate", rate}, {"basins", basins}};
    if (!r->first_failure.empty()) j["first_failure"] = r->first_failure;
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("robots {}, forays {}, trials {}, policy {}, seed {}\n", a.o.robots, a.o.forays,
                            r->trials, a.policy, a.o.seed);
    *ctx.out << fmt::format("converged {}/{} ({:.1f}%)\n", r->converged, r->trials, rate);
    if (!r->first_failure.empty()) *ctx.out << "first divergence: " << r->first_failure << "\n";
    *ctx.out << fmt::format("{:>5} {:>12} {:>12} {:>12} {:>12}\n", "basin", "nodes mean", "k*sum(mu)",
                            "variance", "k*sum(s^2)");
    for (const Basin& b : r->basins)
      *ctx.out << fmt::format("{:>5} {:>12.2f} {:>12.2f} {:>12.2f} {:>12.2f}\n", b.k, b.mean, b.predicted_mean,
                              b.variance, b.predicted_variance);
  }
  if (a.plot_given)
    if (Status s = render_png(gnuplot, convergence_plot(a, *r, rate), a.plot); !s.ok()) return report(ctx, s);
  return r->converged == r->trials ? kExitOk : kExitRefused;
}

}  // namespace

void setup_simulate(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand("simulate", "Run the paper's simulations");
  cmd->require_subcommand(1);
  CLI::App* conv = cmd->add_subcommand("convergence", "Randomised commutation verification (Section IV-G)");
  conv->add_option("--robots", a->o.robots, "Robots R (default 2)")->check(CLI::Range(2, 64));
  conv->add_option("--forays", a->o.forays, "Forays K (default 9)")->check(CLI::Range(1, 1000));
  conv->add_option("--trials", a->o.trials, "Trials M (default 100)")->check(CLI::Range(1, 100000));
  conv->add_option("--mu", a->o.mu, "Mean patch size, one or one per robot (default 10)")->delimiter(',');
  conv->add_option("--sigma", a->o.sigma, "Patch size deviation, one or one per robot (default 2)")->delimiter(',');
  conv->add_option("--seed", a->o.seed, "Random seed (default 1)");
  conv->add_option("--policy", a->policy, "union (default) or match")->check(CLI::IsMember({"union", "match"}));
  conv->add_flag("--json", a->json, "Print JSON");
  CLI::Option* plot = conv->add_option("--plot", a->plot, "Also draw the paper's figure into FILE.png (needs gnuplot)")
                           ->type_name("FILE");
  conv->callback([a, plot, &ctx] {
    a->plot_given = plot->count() > 0;
    ctx.exit_code = run_convergence(ctx, *a);
  });
}

}  // namespace xmap::cli
