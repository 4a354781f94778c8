#include "xmap/merge/fetch.h"

#include <filesystem>

#include "xmap/merge/verify.h"

namespace xmap {
namespace {

Result<FetchReport> verify_and_accept(Quarantine& q, const Format* format, const std::string& remote,
                                      const FetchOptions& options) {
  FetchReport report;
  XMAP_ASSIGN(std::vector<Oid> commits, q.new_commits());
  auto view = q.open_view();
  if (!view.ok()) {
    // A map we hold whose newest commit carries a state that cannot even be opened.
    if (format && !commits.empty() && view.status().code() == Code::not_repository)
      return Error(Code::invalid, "refusing commit {}: its state is no xmap state ({})", commits.back().short_hex(),
                   view.status().message());
    return Error(Code::invalid, "the peer holds no xmap map ({})", view.status().message());
  }
  const Format& want = format ? *format : view->format();
  std::unordered_set<std::string> verified;
  std::function<bool(const Oid&)> trusted = [&](const Oid& id) { return q.known(id); };
  for (const Oid& c : commits) XMAP_TRY(verify_commit(*view, c, want, trusted, verified));
  if (options.check_commit)
    for (const Oid& c : commits) XMAP_TRY(options.check_commit(*view, c));
  XMAP_TRY(q.accept(remote));
  report.branches = q.branches();
  report.head_branch = q.head_branch();
  report.commits = commits.size();
  report.objects = q.stats().received_objects;
  report.bytes = q.stats().received_bytes;
  report.pack_bytes = q.stats().pack_bytes;
  return report;
}

}  // namespace

Result<FetchReport> fetch_verified(const std::string& git_dir, const Format& format, const std::string& url,
                                   const std::string& remote, const FetchOptions& options) {
  XMAP_ASSIGN(auto q, Quarantine::fetch(git_dir, url, options));
  return verify_and_accept(*q, &format, remote, options);
}

Result<FetchReport> clone_verified(const std::string& given_url, const std::string& dir, const std::string& remote,
                                   const FetchOptions& options) {
  std::error_code ec;
  std::string url = given_url;
  if (url.find("://") == std::string::npos && std::filesystem::exists(url, ec))
    url = std::filesystem::absolute(url, ec).lexically_normal().string();
  // Never into something that exists: a failed clone removes DIR, which must then be ours.
  if (std::filesystem::exists(dir, ec)) return Error(Code::conflict, "'{}' already exists", dir);
  XMAP_TRY(init_bare(dir));
  auto fail = [&](Status s) -> Result<FetchReport> {
    std::error_code rm;
    std::filesystem::remove_all(dir, rm);  // a failed clone leaves nothing behind
    return s;
  };
  auto q = Quarantine::fetch(dir, url, options);
  if (!q.ok()) return fail(q.status());
  auto report = verify_and_accept(**q, nullptr, remote, options);
  if (!report.ok()) return fail(report.status());
  Oid head;
  for (const auto& [b, id] : report->branches)
    if (b == report->head_branch) head = id;
  Status s = set_branch(dir, "main", head);
  if (s.ok()) s = remote_add(dir, remote, url);
  if (!s.ok()) return fail(s);
  return report;
}

}  // namespace xmap
