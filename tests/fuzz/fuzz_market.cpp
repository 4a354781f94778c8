// What a peer sends in the market, and files a peer controls: the first byte picks the parser.
// A tender's sample (binary), a ledger (JSON), any JSON message (depth-limited parser), a
// format file.
#include <string_view>

#include "fuzz.h"
#include "xmap/market/beliefs.h"
#include "xmap/market/sampling.h"
#include "xmap/storage/repository.h"
#include "xmap/net/json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 4) {
    case 0: {
      auto s = xmap::decode_sample(text, 4096);
      if (s.ok()) {
        std::string again = xmap::encode_sample(*s);
        XMAP_FUZZ_CHECK(xmap::decode_sample(again, 4096).ok());
      }
      break;
    }
    case 1: {
      auto l = xmap::Ledger::parse(text);
      if (l.ok()) XMAP_FUZZ_CHECK(xmap::Ledger::parse(l->serialize()).ok());
      break;
    }
    case 2: (void)xmap::net::parse_json(text); break;
    default: {
      auto f = xmap::Format::parse(text);
      if (f.ok()) XMAP_FUZZ_CHECK(xmap::Format::parse(f->serialize()).ok());
      break;
    }
  }
  return 0;
}
