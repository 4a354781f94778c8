// xmap vocab: train a place vocabulary from photographs, and describe one.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>

#include "common.h"
#include "vision.h"
#include "xmap/hex.h"
#include "xmap/vision/features.h"
#include "xmap/vision/frames.h"
#include "xmap/vision/vocabulary.h"

namespace xmap::cli {
namespace {

struct TrainArgs {
  std::vector<std::string> inputs;
  std::string output;
  uint32_t k = vision::VocabularyParams{}.k;
  uint32_t levels = vision::VocabularyParams{}.levels;
  uint32_t seed = vision::VocabularyParams{}.seed;
  uint32_t features = vision::FeatureParams{}.features;
  uint32_t max_frames_per_video = 100;
  bool json = false;
};

struct ShowArgs {
  std::string file;
  bool json = false;
};

// git's blob id of the bytes, so the file can be named as git would name it.
std::string blob_oid(std::string_view bytes) {
  Sha1Hasher h;
  std::string header = fmt::format("blob {}", bytes.size());
  h.update(header.data(), header.size() + 1);  // with its NUL
  h.update(bytes.data(), bytes.size());
  Sha1 d = h.finish();
  return to_hex(d);
}

// Written to a temporary file beside `path` and renamed over it, so a failure leaves nothing.
Status write_atomically(const std::string& path, std::string_view bytes) {
  std::string tmp = path + ".XXXXXX";
  int fd = ::mkstemp(tmp.data());
  if (fd < 0) return Error(Code::invalid, "unable to write '{}': {}", path, std::strerror(errno));
  size_t done = 0;
  int err = 0;
  while (done < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      err = errno;
      break;
    }
    done += size_t(n);
  }
  if (!err && ::fchmod(fd, 0644) != 0) err = errno;
  if (!err && ::fsync(fd) != 0) err = errno;
  if (::close(fd) != 0 && !err) err = errno;
  if (!err && std::rename(tmp.c_str(), path.c_str()) != 0) err = errno;
  if (err) {
    ::unlink(tmp.c_str());
    return Error(Code::io, "unable to write '{}': {}", path, std::strerror(err));
  }
  return Status::Ok();
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int run_train(Context& ctx, const TrainArgs& a) {
  auto t0 = std::chrono::steady_clock::now();
  vision::FeatureParams fp;
  fp.features = a.features;
  XMAP_ASSIGN_OR_REPORT(fp, vision::FeatureParams::parse(fp.serialize()));
  std::vector<uint8_t> descriptors;
  std::vector<uint32_t> image_of;
  uint32_t images = 0, frames = 0;
  for (const std::string& input : a.inputs) {
    auto opened = vision::open_frames(input);
    // A missing input is the user's mistake, as an unreadable one is: a refusal, not a failure.
    if (!opened.ok()) return report(ctx, Status(Code::invalid, opened.status().message()));
    std::unique_ptr<vision::FrameSource> source = std::move(opened).value();
    bool video = source->size_hint() == 0;
    cv::Mat gray;
    std::string name;
    for (uint32_t taken = 0; !video || a.max_frames_per_video == 0 || taken < a.max_frames_per_video; ++taken) {
      XMAP_ASSIGN_OR_REPORT(bool more, source->next(&gray, &name));
      if (!more) break;
      ++frames;
      vision::Features f = vision::extract(gray, fp);
      if (f.count() == 0) continue;
      descriptors.insert(descriptors.end(), f.descriptors.begin(), f.descriptors.end());
      image_of.insert(image_of.end(), f.count(), images++);
    }
  }
  double extract_seconds = seconds_since(t0);
  vision::VocabularyParams vp;
  vp.k = a.k;
  vp.levels = a.levels;
  vp.seed = a.seed;
  auto t1 = std::chrono::steady_clock::now();
  XMAP_ASSIGN_OR_REPORT(vision::Vocabulary voc, vision::Vocabulary::train(descriptors, image_of, vp));
  double train_seconds = seconds_since(t1);
  std::string bytes = voc.serialize();
  if (Status s = write_atomically(a.output, bytes); !s.ok()) return report(ctx, s);
  double seconds = seconds_since(t0);
  std::string oid = blob_oid(bytes);
  size_t count = image_of.size();
  if (a.json) {
    nlohmann::json j = {{"file", a.output},       {"frames", frames},
                        {"images", images},       {"descriptors", count},
                        {"k", voc.k()},           {"levels", voc.levels()},
                        {"words", voc.words()},   {"bytes", bytes.size()},
                        {"oid", oid},             {"seconds", seconds},
                        {"extract_seconds", extract_seconds}, {"train_seconds", train_seconds}};
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format(
        "file {}\nframes {}\nimages {}\ndescriptors {}\nk {}\nlevels {}\nwords {}\nbytes {}\noid {}\n"
        "seconds {:.2f} (extract {:.2f}, train {:.2f})\n",
        a.output, frames, images, count, voc.k(), voc.levels(), voc.words(), bytes.size(), oid, seconds,
        extract_seconds, train_seconds);
  }
  return kExitOk;
}

int run_show(Context& ctx, const ShowArgs& a) {
  XMAP_ASSIGN_OR_REPORT(std::string bytes, read_file(a.file, kMaxVocabularyBytes));
  auto voc = vision::Vocabulary::parse(bytes);
  if (!voc.ok()) return report(ctx, voc.status().with_context(a.file + ": "));
  std::string oid = blob_oid(bytes);
  if (a.json) {
    nlohmann::json j = {{"k", voc->k()}, {"levels", voc->levels()}, {"words", voc->words()},
                        {"bytes", bytes.size()}, {"oid", oid}};
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("k {}\nlevels {}\nwords {}\nbytes {}\noid {}\n", voc->k(), voc->levels(), voc->words(),
                            bytes.size(), oid);
  }
  return kExitOk;
}

}  // namespace

void setup_vocab(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand("vocab", "Train or describe a place vocabulary");
  cmd->require_subcommand(1);

  auto t = std::make_shared<TrainArgs>();
  CLI::App* train = cmd->add_subcommand("train", "Train a vocabulary from images, directories or videos");
  train->add_option("INPUT", t->inputs, "Image file, directory of images, or video file")->required();
  train->add_option("-o,--output", t->output, "Vocabulary file to write")->required();
  train->add_option("--k", t->k, "Branching factor (default 10)");
  train->add_option("--levels", t->levels, "Depth of the tree (default 4)");
  train->add_option("--seed", t->seed, "Seed of the k-means++ seeding (default 1)");
  train->add_option("--features", t->features, "ORB features per image (default 1000)");
  train->add_option("--max-frames-per-video", t->max_frames_per_video,
                    "Frames read from each video at most, 0 for all (default 100)");
  train->add_flag("--json", t->json, "Print the summary as JSON");
  train->callback([t, &ctx] { ctx.exit_code = run_train(ctx, *t); });

  auto s = std::make_shared<ShowArgs>();
  CLI::App* show = cmd->add_subcommand("show", "Print the shape and oid of a vocabulary file");
  show->add_option("FILE", s->file, "Vocabulary file")->required();
  show->add_flag("--json", s->json, "Print JSON");
  show->callback([s, &ctx] { ctx.exit_code = run_show(ctx, *s); });
}

}  // namespace xmap::cli
