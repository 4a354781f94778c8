#include "plot.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

extern char** environ;

namespace xmap::cli {
namespace {

bool is_dir(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

bool is_executable_file(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(p.c_str(), X_OK) == 0;
}

std::string parent_of(const std::string& file) {
  std::string d = std::filesystem::path(file).parent_path().string();
  return d.empty() ? "." : d;
}

// Text goes into gnuplot single-quoted, where nothing is interpreted (inside double quotes
// gnuplot runs `backquoted` shell commands); '' is a quote, and a newline is spliced in as
// the expression "\n" between two strings.
std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'')
      q += "''";
    else if (c == '\n')
      q += "'.\"\\n\".'";
    else
      q += c;
  }
  return q + "'";
}

bool has_control(const std::string& s, bool allow_newline) {
  for (unsigned char c : s)
    if ((c < 0x20 && !(allow_newline && c == '\n')) || c == 0x7f) return true;
  return false;
}

// Shortest text that reads back as the same double, so the script is the same on every run.
std::string num(double v) { return fmt::format("{}", v); }

std::string range(const PlotAxis& a) {
  return fmt::format("[{}:{}]", a.min ? num(*a.min) : "*", a.max ? num(*a.max) : "*");
}

const char* style(PlotKind k) {
  switch (k) {
    case PlotKind::lines: return "lines lw 2";
    case PlotKind::points: return "points pt 7 ps 0.8";
    case PlotKind::linespoints: return "linespoints lw 2 pt 7 ps 0.8";
    case PlotKind::errorbars: return "yerrorbars lw 1.5 pt 7 ps 1";
    case PlotKind::band: return "filledcurves fs solid 1.0 noborder";
    case PlotKind::steps: return "steps lw 2";
  }
  return "lines";
}

bool uses_err(PlotKind k) { return k == PlotKind::errorbars || k == PlotKind::band; }

std::string script(const Plot& p, const std::string& output) {
  std::ostringstream s;
  s << "set encoding utf8\n"
    << fmt::format("set terminal png size {},{} font 'DejaVu Sans,10' noenhanced\n", p.width, p.height)
    << "set output " << quote(output) << "\n"
    << "set title " << quote(p.title) << "\n"
    << "set xlabel " << quote(p.x.label) << "\n"
    << "set ylabel " << quote(p.y.label) << "\n"
    << "set xrange " << range(p.x) << "\n"
    << "set yrange " << range(p.y) << "\n"
    << "set key " << p.key << "\n"
    << "set grid lc rgb '#e0e0e0'\n";
  if (p.x.log) s << "set logscale x 10\n";
  if (p.y.log) s << "set logscale y 10\n";
  for (size_t i = 0; i < p.series.size(); ++i) {
    const PlotSeries& d = p.series[i];
    s << "$d" << i << " << EOD\n";
    for (size_t j = 0; j < d.x.size(); ++j) {
      if (d.kind == PlotKind::band)  // x, low, high
        s << num(d.x[j]) << ' ' << num(d.y[j] - d.err[j]) << ' ' << num(d.y[j] + d.err[j]) << '\n';
      else if (uses_err(d.kind))
        s << num(d.x[j]) << ' ' << num(d.y[j]) << ' ' << num(d.err[j]) << '\n';
      else
        s << num(d.x[j]) << ' ' << num(d.y[j]) << '\n';
    }
    s << "EOD\n";
  }
  s << "plot";
  for (size_t i = 0; i < p.series.size(); ++i) {
    const PlotSeries& d = p.series[i];
    std::string color = d.color.empty() && d.kind == PlotKind::band ? "#c8d4ec" : d.color;
    s << (i ? ", \\\n     " : " ") << "$d" << i << " using " << (uses_err(d.kind) ? "1:2:3" : "1:2")
      << " with " << style(d.kind);
    if (!color.empty()) s << " lc rgb '" << color << "'";
    if (d.title.empty())
      s << " notitle";
    else
      s << " title " << quote(d.title);
  }
  s << "\n";
  return s.str();
}

// The last non-empty line of what gnuplot printed, to name its complaint.
std::string last_line(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t^") != std::string::npos) last = line;
  return last;
}

Status run(const std::string& program, const std::string& script_path, const std::string& log_path) {
  posix_spawn_file_actions_t fa;
  if (int e = posix_spawn_file_actions_init(&fa); e != 0)
    return Error(Code::io, "unable to run '{}': {}", program, std::strerror(e));
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  // -d: the default settings, without ~/.gnuplot or any init file, so HOME cannot restyle it.
  std::string arg0 = "gnuplot", arg1 = "-d", arg2 = script_path;
  char* argv[] = {arg0.data(), arg1.data(), arg2.data(), nullptr};
  pid_t pid = 0;
  int e = posix_spawn(&pid, program.c_str(), &fa, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&fa);
  if (e != 0) return Error(Code::io, "unable to run '{}': {}", program, std::strerror(e));
  int wstatus = 0;
  while (::waitpid(pid, &wstatus, 0) < 0)
    if (errno != EINTR) return Error(Code::io, "unable to wait for '{}': {}", program, std::strerror(errno));
  if (WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0) return Status::Ok();
  std::string why = WIFEXITED(wstatus) ? fmt::format("exited {}", WEXITSTATUS(wstatus))
                                       : fmt::format("killed by signal {}", WTERMSIG(wstatus));
  if (WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 127) why += " (could it start?)";
  std::string said = last_line(log_path);
  return Error(Code::io, "gnuplot failed ({}){}{}", why, said.empty() ? "" : ": ", said);
}

bool is_png(const std::string& path) {
  static const char kMagic[8] = {'\x89', 'P', 'N', 'G', '\r', '\n', '\x1a', '\n'};
  char head[8] = {};
  std::ifstream in(path, std::ios::binary);
  return in.read(head, 8) && std::memcmp(head, kMagic, 8) == 0;
}

}  // namespace

Result<Gnuplot> find_gnuplot(Context& ctx) {
  Gnuplot g;
  const char* tmp = ctx.getenv("TMPDIR");
  g.tmpdir = tmp && *tmp ? tmp : "/tmp";
  const char* path = ctx.getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    std::string dir = dirs.substr(start, end - start);
    std::string candidate = (dir.empty() ? std::string(".") : dir) + "/gnuplot";
    if (is_executable_file(candidate)) {
      g.program = candidate;
      return g;
    }
    start = end + 1;
  }
  return Error(Code::io, "gnuplot not found on PATH (install gnuplot-nox)");
}

Status check_plot_file(const std::string& file) {
  if (file.empty()) return Error(Code::invalid, "no file to plot to");
  if (is_dir(file)) return Error(Code::io, "unable to write '{}': Is a directory", file);
  std::string dir = parent_of(file);
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) return Error(Code::io, "unable to write '{}': {}", file, std::strerror(errno));
  if (!S_ISDIR(st.st_mode)) return Error(Code::io, "unable to write '{}': {}", file, std::strerror(ENOTDIR));
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    return Error(Code::io, "unable to write '{}': {}", file, std::strerror(errno));
  return Status::Ok();
}

Status validate_plot(const Plot& p) {
  if (p.width < 64 || p.width > 8192 || p.height < 64 || p.height > 8192)
    return Error(Code::invalid, "plot size {}x{} is out of range (64 to 8192)", p.width, p.height);
  if (p.series.empty()) return Error(Code::invalid, "a plot needs at least one series");
  if (p.key.find_first_not_of("abcdefghijklmnopqrstuvwxyz ") != std::string::npos)
    return Error(Code::invalid, "plot key position '{}' is not a gnuplot position", p.key);
  for (const std::string* t : {&p.title, &p.x.label, &p.y.label})
    if (has_control(*t, true)) return Error(Code::invalid, "plot text holds a control character");
  for (const PlotAxis* a : {&p.x, &p.y})
    for (const auto* b : {&a->min, &a->max})
      if (b->has_value() && (!std::isfinite(**b) || (a->log && **b <= 0)))
        return Error(Code::invalid, "plot axis '{}' has a bad range", a->label);
  for (const PlotSeries& d : p.series) {
    if (has_control(d.title, true)) return Error(Code::invalid, "plot text holds a control character");
    if (d.x.empty() || d.x.size() != d.y.size() || (uses_err(d.kind) ? d.err.size() != d.x.size() : !d.err.empty()))
      return Error(Code::invalid, "plot series '{}' has {} x, {} y and {} err values", d.title, d.x.size(),
                   d.y.size(), d.err.size());
    if (!d.color.empty() &&
        (d.color.size() != 7 || d.color[0] != '#' || d.color.find_first_not_of("0123456789abcdefABCDEF", 1) != std::string::npos))
      return Error(Code::invalid, "plot colour '{}' is not #rrggbb", d.color);
    for (size_t j = 0; j < d.x.size(); ++j) {
      double e = d.err.empty() ? 0 : d.err[j];
      if (!std::isfinite(d.x[j]) || !std::isfinite(d.y[j]) || !std::isfinite(e) || e < 0)
        return Error(Code::invalid, "plot series '{}' has a value that is not a finite number", d.title);
      if ((p.x.log && d.x[j] <= 0) || (p.y.log && d.y[j] <= 0))
        return Error(Code::invalid, "plot series '{}' has a value at or below 0 on a log axis", d.title);
    }
  }
  return Status::Ok();
}

Status render_png(const Gnuplot& g, const Plot& plot, const std::string& file) {
  if (Status s = validate_plot(plot); !s.ok()) return s;
  if (has_control(file, false)) return Error(Code::invalid, "cannot plot to '{}': a control character", file);
  if (Status s = check_plot_file(file); !s.ok()) return s;

  std::string scratch = (std::filesystem::path(g.tmpdir) / "xmap-plot-XXXXXX").string();
  if (!::mkdtemp(scratch.data()))
    return Error(Code::io, "unable to create a scratch directory in '{}': {}", g.tmpdir, std::strerror(errno));
  std::filesystem::path name = std::filesystem::path(file).filename();
  std::string tmp = (std::filesystem::path(parent_of(file)) / ("." + name.string() + ".tmp-XXXXXX")).string();
  int fd = ::mkstemp(tmp.data());
  Status st;
  if (fd < 0) {
    st = Error(Code::io, "unable to write '{}': {}", file, std::strerror(errno));
    tmp.clear();
  } else {
    ::close(fd);
    // mkstemp makes it 0600; a figure is as readable as any file the user makes.
    mode_t mask = ::umask(0);
    ::umask(mask);
    ::chmod(tmp.c_str(), 0666 & ~mask);
    std::string script_path = scratch + "/plot.gp";
    std::ofstream out(script_path, std::ios::binary);
    out << script(plot, tmp);
    out.close();
    if (!out)
      st = Error(Code::io, "unable to write '{}': {}", script_path, std::strerror(errno));
    else
      st = run(g.program, script_path, scratch + "/gnuplot.log");
    if (st.ok() && !is_png(tmp)) st = Error(Code::io, "gnuplot wrote no PNG for '{}'", file);
    if (st.ok() && ::rename(tmp.c_str(), file.c_str()) != 0)
      st = Error(Code::io, "unable to write '{}': {}", file, std::strerror(errno));
    if (!st.ok()) ::unlink(tmp.c_str());
  }
  std::error_code ec;
  std::filesystem::remove_all(scratch, ec);
  return st;
}

}  // namespace xmap::cli
