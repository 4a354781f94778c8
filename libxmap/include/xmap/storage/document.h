// Documents a robot keeps beside its map: one text blob named `name` in the tree of the commit a
// ref points at, e.g. the market ledger (refs/xmap/market/ledger:ledger.json). Every write is a
// commit on top of the last, so `git log REF` shows the document's history, and it survives a
// crash as a map does: the commit lands in one fsynced pack, then the ref moves by
// compare-and-swap (libgit2 writes the ref's lock file and renames it, fsynced when durable);
// a process killed at any point leaves the previous document or the new one, never a torn one.
#pragma once

#include <optional>
#include <string>

#include "xmap/storage/repository.h"

namespace xmap {

struct Document {
  std::string text;
  std::optional<Oid> commit;  // what the ref pointed at when read (nullopt: no document yet)
};

// The document `name` under `ref`: empty text and no commit when the ref does not exist.
// Code::corruption when the ref's tree does not hold a blob `name`.
Result<Document> read_document(const Repository& repo, const std::string& ref, const std::string& name);

// Writes `text` as the new version of the document, on top of `expected` (what read_document
// returned; nullopt for the first). Code::not_fast_forward when another process wrote it
// meanwhile (read again and redo the change).
Result<Oid> write_document(Repository& repo, const std::string& ref, const std::string& name, std::string_view text,
                           const std::optional<Oid>& expected, const Signature& author, std::string_view message);

}  // namespace xmap
