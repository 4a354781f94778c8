// libFuzzer's entry point, which the fuzz targets define; replay_main.cpp runs it over corpus
// files in the normal build, libFuzzer's own main in the fuzzing build (XMAP_FUZZ).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstdio>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

// A property that must hold whatever the input: abort, so that the fuzzer keeps the input.
#define XMAP_FUZZ_CHECK(cond)                                                     \
  do {                                                                            \
    if (!(cond)) {                                                                \
      std::fprintf(stderr, "%s:%d: fuzz property failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                               \
    }                                                                             \
  } while (0)
