// Camera paths (issue 15) against known answers: linear interpolation halfway between two
// keyframes, the distance's geometric mean, a spline that passes through every keyframe and is
// linear on evenly spaced collinear keyframes, keys inherited from the previous keyframe, the
// round trip through the file's JSON, and the errors a bad file gets.
#include "runtime/render/camera_path.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

CameraSettings camera(float azimuth, float distance, Vec3f target) {
  CameraSettings c;
  c.azimuthDegrees = azimuth;
  c.distance = distance;
  c.target = target;
  return c;
}

TEST(CameraPath, LinearInterpolatesAnglesAndTargetAndTheDistanceInItsLogarithm) {
  const CameraPath path({{0, camera(0, 100, {0, 0, 0})}, {10, camera(90, 1, {10, 20, 30})}},
                        CameraPath::Interpolation::kLinear);
  const CameraSettings half = path.at(5);
  EXPECT_FLOAT_EQ(half.azimuthDegrees, 45);
  EXPECT_NEAR(half.distance, 10, 1e-4);  // sqrt(100 * 1)
  EXPECT_FLOAT_EQ(half.target.x, 5);
  EXPECT_FLOAT_EQ(half.target.z, 15);
  // Before the first keyframe and after the last, the camera holds.
  EXPECT_FLOAT_EQ(path.at(-3).azimuthDegrees, 0);
  EXPECT_FLOAT_EQ(path.at(25).azimuthDegrees, 90);
  EXPECT_FLOAT_EQ(path.at(25).distance, 1);
}

TEST(CameraPath, ASplinePassesThroughItsKeyframesAndIsStraightOnEvenCollinearOnes) {
  const CameraPath bent({{0, camera(0, 10, {0, 0, 0})},
                         {4, camera(80, 10, {5, 0, 0})},
                         {6, camera(10, 10, {5, 5, 0})},
                         {20, camera(-30, 10, {0, 0, 0})}},
                        CameraPath::Interpolation::kSpline);
  for (const CameraPath::Keyframe& key : bent.keyframes()) {
    EXPECT_NEAR(bent.at(key.frame).azimuthDegrees, key.camera.azimuthDegrees, 1e-4);
    EXPECT_NEAR(bent.at(key.frame).target.y, key.camera.target.y, 1e-5);
  }
  // Smooth: the azimuth's slope just before keyframe 2 equals the slope just after.
  const double h = 1e-3;
  const double before = (bent.at(4).azimuthDegrees - bent.at(4 - h).azimuthDegrees) / h;
  const double after = (bent.at(4 + h).azimuthDegrees - bent.at(4).azimuthDegrees) / h;
  EXPECT_NEAR(before, after, 0.1);
  const CameraPath straight({{0, camera(0, 10, {0, 0, 0})},
                             {10, camera(20, 10, {1, 0, 0})},
                             {20, camera(40, 10, {2, 0, 0})}},
                            CameraPath::Interpolation::kSpline);
  EXPECT_NEAR(straight.at(3).azimuthDegrees, 6, 1e-4);
  EXPECT_NEAR(straight.at(17).target.x, 1.7, 1e-5);
}

TEST(CameraPath, AFileKeyframeKeepsThePreviousKeyframesValuesItDoesNotGive) {
  RenderSettings base;
  base.camera.elevationDegrees = 33;
  const CameraPath path = CameraPath::fromJson(
      R"({"interpolation": "linear", "keyframes": [
            {"frame": 0, "distance": 50, "target": [1, 2, 3]},
            {"frame": 8, "azimuth": 70},
            {"frame": 9, "elevation": 10}]})",
      base, "path.json");
  ASSERT_EQ(path.keyframes().size(), 3u);
  EXPECT_EQ(path.interpolation(), CameraPath::Interpolation::kLinear);
  EXPECT_FLOAT_EQ(path.keyframes()[0].camera.elevationDegrees, 33);  // the run's
  EXPECT_FLOAT_EQ(path.keyframes()[1].camera.distance, 50);          // the first keyframe's
  EXPECT_FLOAT_EQ(path.keyframes()[1].camera.target.y, 2);
  EXPECT_FLOAT_EQ(path.keyframes()[2].camera.azimuthDegrees, 70);
  EXPECT_FLOAT_EQ(path.keyframes()[2].camera.elevationDegrees, 10);
  // Written and read back: the same keyframes.
  const CameraPath again = CameraPath::fromJson(path.toJson(), RenderSettings{}, "again");
  ASSERT_EQ(again.keyframes().size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(again.keyframes()[k].frame, path.keyframes()[k].frame);
    EXPECT_TRUE(sameCamera(again.keyframes()[k].camera, path.keyframes()[k].camera)) << k;
  }
}

TEST(CameraPath, AKeyframeThatFramesTheDataIsResolvedBeforeInterpolating) {
  CameraPath path({{0, camera(0, 0, {0, 0, 0})}, {10, camera(0, 10, {0, 0, 0})}},
                  CameraPath::Interpolation::kLinear);
  EXPECT_FALSE(path.resolved());
  path.resolve([](const CameraSettings& c) {
    CameraSettings framed = c;
    framed.distance = 1000;
    framed.target = {1, 1, 1};
    return framed;
  });
  ASSERT_TRUE(path.resolved());
  EXPECT_NEAR(path.at(5).distance, 100, 1e-3);  // sqrt(1000 * 10)
  EXPECT_FLOAT_EQ(path.at(5).target.x, 0.5f);
}

TEST(CameraPath, ExtrapolatingCarriesTheMotionOn) {
  const CameraSettings ahead =
      extrapolateCamera(camera(10, 100, {0, 0, 0}), camera(12, 50, {1, 0, 0}), 3);
  EXPECT_NEAR(ahead.azimuthDegrees, 18, 1e-4);
  EXPECT_NEAR(ahead.distance, 50.0 / 8, 1e-3);  // halved three more times
  EXPECT_NEAR(ahead.target.x, 4, 1e-5);
}

struct BadPath {
  const char* name;
  const char* json;
  const char* message;
};

class CameraPathErrors : public ::testing::TestWithParam<BadPath> {};

TEST_P(CameraPathErrors, NameTheProblem) {
  const BadPath& bad = GetParam();
  try {
    CameraPath::fromJson(bad.json, RenderSettings{}, "p.json");
    FAIL() << "no error for " << bad.name;
  } catch (const Error& error) {
    EXPECT_NE(std::string(error.what()).find(bad.message), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("p.json"), std::string::npos) << error.what();
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, CameraPathErrors,
    ::testing::Values(
        BadPath{"not json", "{", "not valid JSON"},
        BadPath{"no keyframes", R"({"keyframes": []})", "at least one keyframe"},
        BadPath{"no frame", R"({"keyframes": [{"azimuth": 3}]})", "a number \"frame\""},
        BadPath{"decreasing", R"({"keyframes": [{"frame": 5}, {"frame": 5}]})",
                "frames must increase"},
        BadPath{"negative", R"({"keyframes": [{"frame": -1}]})", "from 0 to"},
        BadPath{"unknown key", R"({"keyframes": [{"frame": 0, "zoom": 2}]})", "zoom"},
        BadPath{"out of range", R"({"keyframes": [{"frame": 0, "fov": 500}]})", "fov"},
        BadPath{"up changes", R"({"keyframes": [{"frame": 0}, {"frame": 1, "up": "+x"}]})",
                "one up axis"},
        BadPath{"turntable", R"({"keyframes": [{"frame": 0, "turntable": 1}]})", "turntable"},
        BadPath{"interpolation", R"({"interpolation": "cubic", "keyframes": [{"frame": 0}]})",
                "\"linear\" or \"spline\""},
        BadPath{"top-level key", R"({"frames": [], "keyframes": [{"frame": 0}]})",
                "unknown key \"frames\""}),
    [](const ::testing::TestParamInfo<BadPath>& test) {
      std::string name = test.param.name;
      for (char& c : name)
        if (c == ' ' || c == '-') c = '_';
      return name;
    });

}  // namespace
}  // namespace kinvis
