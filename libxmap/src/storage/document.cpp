#include "xmap/storage/document.h"


namespace xmap {

Result<Document> read_document(const Repository& repo, const std::string& ref, const std::string& name) {
  XMAP_ASSIGN(auto commit, repo.read_ref(ref));
  Document doc;
  if (!commit) return doc;
  doc.commit = commit;
  XMAP_ASSIGN(CommitInfo info, repo.read_commit(*commit));
  XMAP_ASSIGN(auto items, repo.list_tree(info.tree));
  for (const auto& item : items) {
    if (item.name != name) continue;
    if (item.mode != 0100644) break;
    XMAP_ASSIGN(doc.text, repo.read_blob(item.id));
    return doc;
  }
  return Error(Code::corruption, "'{}' holds no blob '{}'", ref, name);
}

Result<Oid> write_document(Repository& repo, const std::string& ref, const std::string& name, std::string_view text,
                           const std::optional<Oid>& expected, const Signature& author, std::string_view message) {
  auto batch = repo.begin_write();
  Oid blob = batch->add_blob(text);
  Oid tree = batch->add_tree({{name, 0100644, blob}});
  std::vector<Oid> parents;
  if (expected) parents.push_back(*expected);
  XMAP_ASSIGN(Oid commit, batch->add_commit(tree, parents, author, author, message));
  XMAP_TRY(batch->flush());
  XMAP_TRY(repo.update_ref(ref, expected, commit, "xmap: write document"));
  return commit;
}

}  // namespace xmap
