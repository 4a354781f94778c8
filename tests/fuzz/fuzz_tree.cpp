// The tree validator of fetch (verify_commit): the input is the root tree object of a received
// state, as git stores it (mode SP name NUL 20-byte id, repeated), committed on top of a base
// repository that holds a few recorded nodes, so that subtree and blob ids copied from the seed
// lead into real objects. libgit2 parses the tree; xmap's verifier must refuse it or accept it,
// never crash, whatever it holds.
//
// XMAP_FUZZ_SEED_OUT=FILE writes the base state's own root tree there (the corpus's seed).
#include <git2.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "fuzz.h"
#include "xmap/merge/verify.h"
#include "xmap/model/jsonl.h"
#include "xmap/storage/patch.h"

namespace {

constexpr const char* kNodes =
    R"({"id":"a0000000-0000-4000-8000-000000000001","t":1.5,"product":"cam-1","quality":{"score":0.1},)"
    R"("descriptors":{"kind":"orb","bytes":4,"data":"AQgPIg=="},"keypoints":[[1,2]],"landmarks":[[1,0.25,-1]]})"
    "\n"
    R"({"id":"a0000000-0000-4000-8000-000000000002","t":2.5,"product":"cam-2","quality":{"score":0.2},)"
    R"("descriptors":{"kind":"orb","bytes":4,"data":"Ag8cQQ=="},"keypoints":[[2,4]],"landmarks":[[2,0.25,-1]],)"
    R"("edges":[{"to":"a0000000-0000-4000-8000-000000000001","kind":"odometry","translation":[1,0,0],"rotation":[1,0,0,0]}]})"
    "\n";

struct Base {
  std::string dir;
  std::optional<xmap::Repository> repo;
  git_repository* git = nullptr;
  xmap::Oid head;
  xmap::Format format;
};

Base& base() {
  static Base b = [] {
    Base out;
    char tmpl[] = "/tmp/xmap-fuzz-tree-XXXXXX";
    out.dir = std::string(::mkdtemp(tmpl)) + "/base.xmap";
    xmap::InitOptions init;
    auto repo = xmap::Repository::init(out.dir, init);
    if (!repo.ok()) std::abort();
    auto patch = xmap::parse_patch_jsonl(xmap::make_padded(kNodes), "seed", "robot1");
    if (!patch.ok()) std::abort();
    xmap::PatchOptions o;
    o.agent = "robot1";
    o.time = 1700000000;
    if (!xmap::record_patch(*repo, *patch, "seed", o).ok()) std::abort();
    out.head = *repo->head();
    out.format = repo->format();
    out.repo.emplace(std::move(*repo));
    git_libgit2_init();
    if (git_repository_open(&out.git, out.dir.c_str()) != 0) std::abort();
    if (const char* seed = std::getenv("XMAP_FUZZ_SEED_OUT")) {
      auto info = out.repo->read_commit(out.head);
      git_odb* odb = nullptr;
      git_odb_object* obj = nullptr;
      git_oid t;
      git_oid_fromstr(&t, info->tree.hex().c_str());
      git_repository_odb(&odb, out.git);
      git_odb_read(&obj, odb, &t);
      std::ofstream(seed, std::ios::binary)
          .write(static_cast<const char*>(git_odb_object_data(obj)), std::streamsize(git_odb_object_size(obj)));
      git_odb_object_free(obj);
      git_odb_free(odb);
    }
    // Removed at exit: by a copy that outlives the statics (their destructors run first).
    static const std::string* scratch = new std::string(std::filesystem::path(out.dir).parent_path());
    std::atexit([] { std::filesystem::remove_all(*scratch); });
    return out;
  }();
  return b;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Base& b = base();
  git_odb* odb = nullptr;
  if (git_repository_odb(&odb, b.git) != 0) std::abort();
  git_oid tree, commit;
  // A tree object as received: libgit2 stores it as it is, parsing comes later.
  if (git_odb_write(&tree, odb, data, size, GIT_OBJECT_TREE) != 0) {
    git_odb_free(odb);
    return 0;
  }
  char hex[GIT_OID_HEXSZ + 1];
  git_oid_tostr(hex, sizeof hex, &tree);
  std::string body = std::string("tree ") + hex + "\nparent " + b.head.hex() +
                     "\nauthor robot2 <robot2@xmap> 1700000000 +0000\ncommitter robot2 <robot2@xmap> 1700000000 +0000\n\nfuzz\n";
  if (git_odb_write(&commit, odb, body.data(), body.size(), GIT_OBJECT_COMMIT) != 0) std::abort();
  git_odb_free(odb);
  git_oid_tostr(hex, sizeof hex, &commit);
  auto id = xmap::Oid::parse(hex);
  if (!id) std::abort();
  std::unordered_set<std::string> verified;
  auto trusted = [](const xmap::Oid&) { return false; };
  auto s = xmap::verify_commit(*b.repo, *id, b.format, trusted, verified);
  (void)s;
  return 0;
}
