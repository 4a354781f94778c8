#include <openssl/evp.h>

#include <stdexcept>

#include "xmap/hex.h"

namespace xmap {

// OpenSSL's SHA-1 uses the CPU's SHA extensions (~1.8 GB/s here), ten times libgit2's
// collision-detecting implementation; object ids are identical for all non-colliding input.
Sha1Hasher::Sha1Hasher() : ctx_(EVP_MD_CTX_new()) {
  if (!ctx_ || EVP_DigestInit_ex(static_cast<EVP_MD_CTX*>(ctx_), EVP_sha1(), nullptr) != 1)
    throw std::bad_alloc();
}

Sha1Hasher::~Sha1Hasher() { EVP_MD_CTX_free(static_cast<EVP_MD_CTX*>(ctx_)); }

void Sha1Hasher::update(const void* data, size_t size) {
  EVP_DigestUpdate(static_cast<EVP_MD_CTX*>(ctx_), data, size);
}

Sha1 Sha1Hasher::finish() {
  Sha1 out{};
  unsigned int len = 0;
  EVP_DigestFinal_ex(static_cast<EVP_MD_CTX*>(ctx_), out.data(), &len);
  return out;
}

Sha1 sha1(std::span<const uint8_t> bytes) {
  Sha1Hasher h;
  h.update(bytes.data(), bytes.size());
  return h.finish();
}

}  // namespace xmap
