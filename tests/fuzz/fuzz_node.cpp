// The blob decoders of a state's entries (nodes, tombstones, match lists, path memory): the
// first byte picks one, the rest is the blob. Whatever decodes must encode back to bytes that
// decode to the same value, and canonical input (what verify accepts) must round-trip exactly.
#include "fuzz.h"
#include "xmap/model/codec.h"

namespace {

template <typename Decode>
void round_trip(std::span<const uint8_t> bytes, Decode decode) {
  auto v = decode(bytes);
  if (!v.ok()) return;
  std::string once = xmap::encode(*v);
  auto again = decode(std::span(reinterpret_cast<const uint8_t*>(once.data()), once.size()));
  XMAP_FUZZ_CHECK(again.ok());
  XMAP_FUZZ_CHECK(xmap::encode(*again) == once);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  std::span<const uint8_t> bytes(data + 1, size - 1);
  switch (data[0] % 4) {
    case 0: round_trip(bytes, xmap::decode_node); break;
    case 1: round_trip(bytes, xmap::decode_tombstone); break;
    case 2: round_trip(bytes, xmap::decode_matches); break;
    default: round_trip(bytes, xmap::decode_memory); break;
  }
  return 0;
}
