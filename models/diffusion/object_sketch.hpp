// Object sketch extraction (the paper's "Canny+GD", Sec. IV-E3) and the
// sketch's corner points for the image attention loss
// (shared/spec/graspcontrol.md sections 1 and 3.3).
//
// extract_object_sketch: object image -> grayscale -> Canny -> Gaussian blur
// -> dilation -> binarise (any response > 0 is line, as LAS-Diffusion's
// get_sketch) -> black lines (0) on white (255) -> padded with white to a
// square (aspect kept, centred) -> resized to `size` x `size` (INTER_AREA).
// RGBA input is composited on white first (LAS-Diffusion's preprocessing).
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "engine/status.hpp"

namespace grasprt::diffusion {

struct SketchOptions {
  int size = 256;           // output side in pixels (the paper's 256 x 256)
  double canny_low = 50.0;  // Canny hysteresis thresholds on 8-bit gray
  double canny_high = 150.0;
  int canny_aperture = 3;   // Sobel aperture: 3, 5 or 7
  int blur_kernel = 3;      // Gaussian kernel side (odd, >= 1; 1 = off)
  double blur_sigma = 0.0;  // 0: OpenCV derives sigma from the kernel side
  int dilate_kernel = 3;    // square structuring element side (>= 1; 1 = off)
  int dilate_iterations = 1;
};

// Returns an 8-bit single-channel size x size image. Errors: kInvalidArgument
// for an empty image, an unsupported depth/channel count or bad options.
Result<cv::Mat> extract_object_sketch(const cv::Mat& image, const SketchOptions& options = {});

// Reads an image file (PNG/JPEG/...; alpha kept). kIo if it cannot be read.
Result<cv::Mat> read_image(const std::string& path);
// Writes through a temporary file and a rename (never a half-written file).
Status write_image(const std::string& path, const cv::Mat& image);

// Ensures a sketch is `size` x `size`, 8-bit, one channel: converts colour to
// gray and resizes (INTER_AREA) with a note in *note; empty input is
// kInvalidArgument.
Result<cv::Mat> conform_sketch(const cv::Mat& sketch, int size, std::string* note = nullptr);

struct CornerOptions {
  int max_corners = 8;          // bounded count (strongest first)
  double quality_level = 0.01;  // relative to the strongest corner response
  double min_distance = 8.0;    // pixels, in the sketch
  int block_size = 3;
  bool use_harris = false;  // false: Shi-Tomasi min-eigenvalue
  double harris_k = 0.04;
  int grid = 16;  // attention grid side
};

struct SketchCorners {
  std::vector<cv::Point2f>
      points;              // strongest first (goodFeaturesToTrack order), sub-pixel not refined
  std::vector<int> cells;  // row-major cell of each point in the grid x grid map
  std::vector<int>
      unique_cells;  // cells without repeats, in first-seen (strength) order: the set H
};

// Corners of a sketch (8-bit gray, any size). A blank sketch gives no
// corners (not an error). kInvalidArgument for an empty image or bad options.
Result<SketchCorners> sketch_corners(const cv::Mat& sketch, const CornerOptions& options = {});

// Row-major grid cell of pixel (x, y) in a width x height image.
int point_to_cell(cv::Point2f p, int width, int height, int grid);

}  // namespace grasprt::diffusion
