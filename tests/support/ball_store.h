// A small store for the runtime's volume tests: a ball in a 64³ volume, preprocessed with
// 16³ bricks into three levels (125, 27 and 1 bricks; some of level 0's are empty).
#pragma once

#include <string>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "base/progress.h"
#include "preprocess/preprocess.h"
#include "preprocess/procedural.h"
#include "tests/support/test_support.h"

namespace kinvis::testing {

// Writes the store to `path`. On one thread: the pipeline hands tiles between threads inside
// Debian's libtbb, which ThreadSanitizer cannot see into, and the brick cache's suite is its
// ThreadSanitizer check.
// Other sizes make other balls (the fuzz seed is 16^3 in 8^3 bricks).
// `derivedEverywhere`: preprocess --derived-fields everywhere.
inline void writeBallStore(const std::string& path, Index3 dims = {64, 64, 64}, int brickSize = 16,
                           double radius = 0.3, bool derivedEverywhere = false,
                           ScalarType type = ScalarType::kU16) {
  ProceduralParams params;
  params.type = type;
  params.shape = ProceduralShape::kSphere;
  params.dims = dims;
  params.radius = radius;
  ProceduralVolume volume(params);
  PreprocessOptions options;
  options.outputPath = path;
  options.brickSize = brickSize;
  options.fields.derivedEverywhere = derivedEverywhere;
  Progress quiet(ProgressStyle::kQuiet);
  tbb::task_arena(1).execute([&] { preprocessVolume(volume, options, quiet); });
}

// A suite that shares one ball store, written before its first test.
class BallStoreSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    directory_ = new ScratchDir("ball-store");
    path_ = new std::string(directory_->file("ball.kvs"));
    writeBallStore(*path_);
  }
  static void TearDownTestSuite() {
    delete path_;
    delete directory_;
    path_ = nullptr;
    directory_ = nullptr;
  }
  static const std::string& storePath() { return *path_; }

 private:
  static inline ScratchDir* directory_ = nullptr;
  static inline std::string* path_ = nullptr;
};

}  // namespace kinvis::testing
