#include "xmap/vision/products.h"

#include <fmt/format.h>

#include <map>

namespace xmap::vision {
namespace {

class WordsPolicy final : public ProductPolicy {
 public:
  WordsPolicy(std::shared_ptr<const Vocabulary> vocab, uint32_t level) : vocab_(std::move(vocab)), level_(level) {}
  std::string name() const override { return "words"; }

  std::optional<std::string> product(const Node& node) const override {
    if (node.descriptors.size != kDescriptorBytes || node.descriptors.count() == 0 || vocab_->empty())
      return std::nullopt;
    // quantise() reports the tree node `levels_up` above the leaves; `level_` counts down from
    // the root.
    const uint32_t up = vocab_->levels() - level_;
    std::map<TreeNodeId, uint32_t> votes;
    for (uint32_t i = 0; i < node.descriptors.count(); ++i) {
      TreeNodeId at = 0;
      vocab_->quantise(node.descriptors.data.data() + size_t(i) * kDescriptorBytes, up, &at);
      ++votes[at];
    }
    TreeNodeId best = 0;
    uint32_t most = 0;
    for (const auto& [id, n] : votes)
      if (n > most) most = n, best = id;  // map order: ties go to the smaller id
    return fmt::format("words/{}/{}", level_, best);
  }

  std::vector<std::string> adjacent(const std::string&) const override { return {}; }

 private:
  std::shared_ptr<const Vocabulary> vocab_;
  uint32_t level_;
};

}  // namespace

std::unique_ptr<ProductPolicy> make_words_policy(std::shared_ptr<const Vocabulary> vocab, uint32_t level) {
  return std::make_unique<WordsPolicy>(std::move(vocab), level);
}

}  // namespace xmap::vision
