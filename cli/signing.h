// Signed patches: commits signed as git signs them with gpg.format=ssh, so that
// `git verify-commit` checks them too, and checked against the fleet's allowed signers.
//
// Configuration, git's own keys where git has one (xmap-signers(1)):
//   commit.gpgSign=true, gpg.format=ssh, user.signingKey=KEY   every commit xmap writes is signed
//   gpg.ssh.program                                            the ssh-keygen to run (default: PATH)
//   gpg.ssh.allowedSignersFile                                 who may sign (xmap signers add)
//   xmap.requireSigned=true                                    fetch, pull, merge, trade and
//                                                              fsck COMMIT refuse a commit that is
//                                                              not signed by an allowed signer
//                                                              under its committer's name
#pragma once

#include <functional>
#include <string>

#include "common.h"
#include "xmap/storage/remote.h"

namespace xmap::cli {

// Makes `repo` sign the commits it writes when commit.gpgSign is set. Code::invalid when the
// configuration asks for signing that xmap cannot do (another gpg.format, no user.signingKey).
Status configure_signer(Context& ctx, Repository& repo);

// The allowed signers file gpg.ssh.allowedSignersFile names (~/ expanded), empty when unset.
std::string allowed_signers_file(const Repository& repo);

// What a repository that requires signed patches checks of a commit; nullptr when it does not.
using CommitCheck = std::function<Status(const Repository& view, const Oid& commit)>;
Result<CommitCheck> signature_check(Context& ctx, const Repository& repo);

// Sets options.check_commit to signature_check's, when the repository requires signed patches.
Status add_signature_check(Context& ctx, const Repository& repo, FetchOptions& options);

// The commits of `tip` not reachable from `ours`, each through `check` (merge and its kin).
Status check_commits(const Repository& repo, const CommitCheck& check, const Oid& tip, const std::optional<Oid>& ours);

void setup_signers(CLI::App& app, Context& ctx);

}  // namespace xmap::cli
