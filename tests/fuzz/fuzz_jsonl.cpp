// The JSON-lines reader of xmap record: any bytes, as a file of patch lines.
#include <string>

#include "fuzz.h"
#include "xmap/model/jsonl.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string text = xmap::make_padded(std::string(reinterpret_cast<const char*>(data), size));
  auto p = xmap::parse_patch_jsonl(text, "fuzz.jsonl", "robot1");
  (void)p;
  return 0;
}
