#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>

#include "models/diffusion/object_sketch.hpp"
#include "models/diffusion/sample_object.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::diffusion {
namespace {

const std::string kSamples = std::string(GRASPRT_SOURCE_DIR) + "/models/data/";

TEST(ObjectSketch, BlackLinesOnWhiteAtModelSize) {
  const cv::Mat mug = draw_sample_mug(320);
  auto s = extract_object_sketch(mug);
  ASSERT_TRUE(s.is_ok()) << s.status().to_string();
  EXPECT_EQ(s->rows, 256);
  EXPECT_EQ(s->cols, 256);
  EXPECT_EQ(s->type(), CV_8UC1);
  const double line_fraction = cv::countNonZero(*s < 128) / (256.0 * 256.0);
  EXPECT_GT(line_fraction, 0.02);  // the outline is there...
  EXPECT_LT(line_fraction, 0.25);  // ...and the background is white
  EXPECT_EQ(s->at<uint8_t>(2, 2), 255);
  // A column through the body's left edge (x = 70/256) must cross a line.
  bool crossed = false;
  for (int y = 100; y < 180; ++y) crossed |= s->at<uint8_t>(y, 70) < 128;
  EXPECT_TRUE(crossed);
}

TEST(ObjectSketch, NonSquareAndRgbaInputs) {
  cv::Mat wide(100, 300, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::rectangle(wide, cv::Point(120, 20), cv::Point(180, 80), cv::Scalar(0, 0, 0), cv::FILLED);
  auto s = extract_object_sketch(wide, SketchOptions{.size = 64});
  ASSERT_TRUE(s.is_ok());
  EXPECT_EQ(s->size(), cv::Size(64, 64));
  EXPECT_EQ(s->at<uint8_t>(2, 32), 255);  // the white padding above the image
  cv::Mat rgba(64, 64, CV_8UC4,
               cv::Scalar(0, 0, 0, 0));  // fully transparent: white after compositing
  cv::circle(rgba, cv::Point(32, 32), 15, cv::Scalar(0, 0, 0, 255), cv::FILLED);
  auto r = extract_object_sketch(rgba, SketchOptions{.size = 64});
  ASSERT_TRUE(r.is_ok());
  EXPECT_GT(cv::countNonZero(*r < 128), 30);
  EXPECT_EQ(r->at<uint8_t>(0, 0), 255);
}

TEST(ObjectSketch, BadInputIsAClearError) {
  auto e = extract_object_sketch(cv::Mat());
  EXPECT_EQ(e.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("empty image"), std::string::npos);
  cv::Mat two(10, 10, CV_8UC2, cv::Scalar(0));
  EXPECT_NE(extract_object_sketch(two).status().message().find("channel count 2"),
            std::string::npos);
  EXPECT_EQ(
      extract_object_sketch(draw_sample_mug(64), SketchOptions{.blur_kernel = 4}).status().code(),
      ErrorCode::kInvalidArgument);
  EXPECT_EQ(read_image("/nonexistent/x.png").status().code(), ErrorCode::kIo);
  EXPECT_EQ(sketch_corners(cv::Mat()).status().code(), ErrorCode::kInvalidArgument);
}

TEST(ObjectSketch, ConformResizesWithANote) {
  cv::Mat s(128, 128, CV_8UC1, cv::Scalar(255));
  std::string note;
  auto r = conform_sketch(s, 256, &note);
  ASSERT_TRUE(r.is_ok());
  EXPECT_EQ(r->size(), cv::Size(256, 256));
  EXPECT_NE(note.find("resized to 256x256"), std::string::npos);
  note.clear();
  r = conform_sketch(*r, 256, &note);
  EXPECT_TRUE(note.empty());
}

TEST(SketchCorners, StrongestFirstBoundedAndMappedToCells) {
  cv::Mat img(256, 256, CV_8UC1, cv::Scalar(255));
  cv::rectangle(img, cv::Point(40, 60), cv::Point(200, 180), cv::Scalar(0), 3);
  auto c = sketch_corners(img, CornerOptions{.max_corners = 4, .min_distance = 20});
  ASSERT_TRUE(c.is_ok());
  ASSERT_EQ(c->points.size(), 4u);
  std::vector<int> cells = c->unique_cells;
  std::sort(cells.begin(), cells.end());
  // Corners of the rectangle: (40,60) (200,60) (40,180) (200,180) -> cells row*16+col.
  const std::vector<int> want = {3 * 16 + 2, 3 * 16 + 12, 11 * 16 + 2, 11 * 16 + 12};
  EXPECT_EQ(cells, want);
  auto c2 = sketch_corners(img, CornerOptions{.max_corners = 2, .min_distance = 20});
  ASSERT_TRUE(c2.is_ok());
  EXPECT_EQ(c2->points.size(), 2u);
  EXPECT_EQ(point_to_cell({255.9f, 255.9f}, 256, 256, 16), 255);
  EXPECT_EQ(point_to_cell({0.0f, 16.0f}, 256, 256, 16), 16);
  auto blank = sketch_corners(cv::Mat(64, 64, CV_8UC1, cv::Scalar(255)));
  ASSERT_TRUE(blank.is_ok());
  EXPECT_TRUE(blank->points.empty());
}

// The shipped samples are what the code makes (set GRASPRT_REGENERATE_SAMPLES=1 to rewrite them).
TEST(SampleObject, ShippedSamplesAreUpToDate) {
  const cv::Mat mug = draw_sample_mug(256);
  auto sketch = extract_object_sketch(mug);
  ASSERT_TRUE(sketch.is_ok());
  if (std::getenv("GRASPRT_REGENERATE_SAMPLES")) {
    std::filesystem::create_directories(kSamples);
    ASSERT_TRUE(write_image(kSamples + "sample_mug.png", mug).is_ok());
    ASSERT_TRUE(write_image(kSamples + "sample_mug_sketch.png", *sketch).is_ok());
  }
  auto shipped = read_image(kSamples + "sample_mug_sketch.png");
  ASSERT_TRUE(shipped.is_ok()) << shipped.status().to_string();
  ASSERT_EQ(shipped->size(), sketch->size());
  EXPECT_EQ(cv::countNonZero(*shipped != *sketch), 0);
  auto shipped_mug = read_image(kSamples + "sample_mug.png");
  ASSERT_TRUE(shipped_mug.is_ok());
  cv::Mat diff;
  cv::absdiff(*shipped_mug, mug, diff);
  EXPECT_EQ(cv::countNonZero(diff.reshape(1)), 0);
  std::ifstream f(kSamples + "sample_instruction.txt");
  std::string line;
  std::getline(f, line);
  EXPECT_EQ(line, sample_instruction());
  auto corners = sketch_corners(*shipped);
  ASSERT_TRUE(corners.is_ok());
  EXPECT_GE(corners->unique_cells.size(), 4u);
}

}  // namespace
}  // namespace grasprt::diffusion
