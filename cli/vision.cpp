#include "vision.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include "xmap/storage/live.h"

namespace xmap::cli {

namespace fs = std::filesystem;

Result<std::string> read_file(const std::string& path, size_t limit) {
  std::error_code ec;
  auto size = fs::file_size(path, ec);
  if (ec) return Error(Code::invalid, "cannot read '{}': {}", path, ec.message());
  if (size > limit) return Error(Code::invalid, "'{}' is too large ({} bytes, at most {})", path, size, limit);
  std::ifstream in(path, std::ios::binary);
  std::string data(size, '\0');
  if (!in.read(data.data(), static_cast<std::streamsize>(size))) return Error(Code::invalid, "cannot read '{}'", path);
  return data;
}

Result<std::string> default_vocabulary_path(Context& ctx) {
  if (const char* env = ctx.getenv("XMAP_VOCABULARY"); env && *env) return std::string(env);
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  std::vector<fs::path> tried;
  if (!ec) {
    tried.push_back(exe.parent_path() / "share/xmap/default.xvoc");
    tried.push_back(exe.parent_path().parent_path() / "share/xmap/default.xvoc");
  }
  for (const auto& p : tried)
    if (fs::is_regular_file(p, ec)) return p.string();
  std::string list;
  for (const auto& p : tried) list += (list.empty() ? "" : ", ") + p.string();
  return Error(Code::invalid,
               "no default vocabulary (looked in {}); set XMAP_VOCABULARY, or give --vocabulary FILE or "
               "--vocabulary none",
               list.empty() ? "nowhere: /proc/self/exe unreadable" : list);
}

Result<std::shared_ptr<const vision::Vocabulary>> repo_vocabulary(const Repository& repo) {
  if (!repo.format().vocabulary)
    return Error(Code::invalid,
                 "this map has no place vocabulary (it was made with xmap init --vocabulary none): it cannot "
                 "see; record JSON with --nodes");
  XMAP_ASSIGN(std::string bytes, repo.vocabulary());
  XMAP_ASSIGN(vision::Vocabulary v, vision::Vocabulary::parse(bytes));
  return std::shared_ptr<const vision::Vocabulary>(std::make_shared<vision::Vocabulary>(std::move(v)));
}

Result<vision::FeatureParams> repo_features(const Repository& repo) {
  if (repo.format().features.empty()) return vision::FeatureParams{};
  return vision::FeatureParams::parse(repo.format().features);
}

Result<std::unique_ptr<vision::Localiser>> repo_localiser(const Repository& repo, const Oid& state) {
  XMAP_ASSIGN(auto vocab, repo_vocabulary(repo));
  XMAP_ASSIGN(vision::FeatureParams features, repo_features(repo));
  auto loc = std::make_unique<vision::Localiser>(vocab, features, vision::LocaliserParams{});
  Status s = repo.for_each(state, EntryKind::node, [&](const Uuid&, const Oid& blob) -> Status {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    loc->add(n);
    return Status::Ok();
  });
  if (!s.ok()) return s;
  return loc;
}

std::function<std::vector<Uuid>(const Uuid&)> live_neighbours(const Repository& repo, const Oid& state) {
  return [&repo, state](const Uuid& id) {
    std::vector<Uuid> out;
    auto edges = live_edges(repo, state, id);
    if (edges.ok())
      for (const LiveEdge& e : *edges) out.push_back(e.to);
    return out;
  };
}

Result<std::unique_ptr<Matcher>> repo_matcher(const Repository& repo) {
  if (!repo.format().vocabulary) return std::unique_ptr<Matcher>();
  XMAP_ASSIGN(auto vocab, repo_vocabulary(repo));
  return vision::make_localiser_matcher(vocab);
}

}  // namespace xmap::cli
