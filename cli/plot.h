// Figures for the commands that reproduce the paper's plots: a small description of a 2-D
// plot that a command fills in, and one call that has gnuplot (its png terminal, libgd) draw it
// into a PNG file. The library computes; only the CLI draws, and only through this header.
//
//   Plot p;
//   p.title = "converged 100/100";
//   p.x.label = "basin k";
//   p.series.push_back({"k·Σμ_i", PlotKind::lines, xs, ys});
//   XMAP_ASSIGN_OR_REPORT(Gnuplot g, find_gnuplot(ctx));
//   if (Status s = render_png(g, p, "fig.png"); !s.ok()) return report(ctx, s);
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "common.h"

namespace xmap::cli {

enum class PlotKind {
  lines,        // (x, y) joined by straight lines
  points,       // a marker at each (x, y)
  linespoints,  // both
  errorbars,    // a marker at (x, y) and a vertical bar from y - err to y + err
  band,         // the area between y - err and y + err, filled; put it first, later series
                // draw over it
  steps,        // (x, y) as a staircase: y holds from x until the next x
};

struct PlotSeries {
  std::string title;  // the key's entry; empty leaves the series out of the key
  PlotKind kind = PlotKind::lines;
  std::vector<double> x, y;
  std::vector<double> err;  // errorbars and band: one half-width per point; others: empty
  std::string color;        // "#rrggbb"; empty takes gnuplot's next colour (a light one for bands)
};

struct PlotAxis {
  std::string label;
  bool log = false;                // base-10 log scale; every x (or y) must then be > 0
  std::optional<double> min, max;  // the range; gnuplot chooses where empty
};

struct Plot {
  std::string title;  // "\n" starts a second line
  PlotAxis x, y;
  std::vector<PlotSeries> series;  // drawn in this order
  int width = 800, height = 600;   // pixels, 64 to 8192
  std::string key = "top left";    // where the key goes, in gnuplot's words ("bottom right", ...)
};

// Where gnuplot is and where its scratch files go.
struct Gnuplot {
  std::string program;  // the executable, as a path
  std::string tmpdir;   // a directory for the scratch directory
};

// Finds the executable "gnuplot" in the directories of PATH (ctx.getenv), scratch space in
// TMPDIR (else /tmp). Error io: "gnuplot not found on PATH (install gnuplot-nox)".
Result<Gnuplot> find_gnuplot(Context& ctx);

// Checks, before a long computation, that `file` can be written: its directory exists, is a
// directory and is writable, and `file` itself is not a directory. Error io, naming the path.
// render_png checks again (and is the one that can be trusted); this only fails early.
Status check_plot_file(const std::string& file);

// Checks a plot: x, y (and err, for errorbars and band) of one length, finite numbers, positive
// values on a log axis, errors not negative, colours of the form #rrggbb, a size in range, a
// key with letters and spaces only. Error invalid.
Status validate_plot(const Plot& plot);

// Draws `plot` into the PNG `file`. Writes the data (inline) and a gnuplot script into a scratch
// directory, runs `gnuplot -d SCRIPT` (no shell, no init files, stdin /dev/null, output captured)
// with the script's output set to a temporary file beside `file`, and renames that over `file`
// only when gnuplot exited 0 and wrote a PNG. On every failure `file` is untouched and the
// temporary file and scratch directory are removed. The same plot gives the same bytes with
// the same gnuplot, libgd and fonts (the text uses the TrueType font "DejaVu Sans", found
// through fontconfig; gnuplot falls back to its built-in font when it is missing).
// Errors: invalid (validate_plot, a control character in `file`), io (the file, the scratch
// directory, gnuplot failing to start or exiting non-zero — with the last line it printed —
// or writing no PNG).
Status render_png(const Gnuplot& gnuplot, const Plot& plot, const std::string& file);

}  // namespace xmap::cli
