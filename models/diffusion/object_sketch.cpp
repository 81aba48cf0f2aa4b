#include "models/diffusion/object_sketch.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "engine/file_util.hpp"

namespace grasprt::diffusion {
namespace {

Status bad(const std::string& m) {
  return make_error(ErrorCode::kInvalidArgument, m);
}

Result<cv::Mat> to_gray8(const cv::Mat& image, const char* what) {
  if (image.empty()) return bad(std::string(what) + ": empty image");
  cv::Mat img = image;
  if (img.depth() != CV_8U) {
    if (img.depth() == CV_16U) {
      img.convertTo(img, CV_8U, 1.0 / 257.0);
    } else if (img.depth() == CV_32F || img.depth() == CV_64F) {
      img.convertTo(img, CV_8U, 255.0);  // float images are taken as [0, 1]
    } else {
      return bad(std::string(what) + ": unsupported pixel depth");
    }
  }
  cv::Mat gray;
  switch (img.channels()) {
    case 1:
      gray = img;
      break;
    case 3:
      cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
      break;
    case 4: {  // composite on white, then gray
      cv::Mat bgr(img.size(), CV_8UC3);
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
          const cv::Vec4b p = img.at<cv::Vec4b>(y, x);
          const int a = p[3];
          cv::Vec3b& o = bgr.at<cv::Vec3b>(y, x);
          for (int c = 0; c < 3; ++c)
            o[c] = static_cast<uint8_t>((p[c] * a + 255 * (255 - a) + 127) / 255);
        }
      cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
      break;
    }
    default:
      return bad(std::string(what) + ": unsupported channel count " +
                 std::to_string(img.channels()));
  }
  return gray;
}

cv::Mat pad_square_white(const cv::Mat& gray) {
  const int side = std::max(gray.rows, gray.cols);
  if (gray.rows == gray.cols) return gray;
  cv::Mat out(side, side, CV_8UC1, cv::Scalar(255));
  gray.copyTo(out(cv::Rect((side - gray.cols) / 2, (side - gray.rows) / 2, gray.cols, gray.rows)));
  return out;
}

}  // namespace

Result<cv::Mat> extract_object_sketch(const cv::Mat& image, const SketchOptions& o) {
  if (o.size < 8 || o.size > 8192) return bad("sketch: size must be in [8, 8192]");
  if (!(o.canny_low >= 0 && o.canny_high >= o.canny_low))
    return bad("sketch: need 0 <= canny_low <= canny_high");
  if (o.canny_aperture != 3 && o.canny_aperture != 5 && o.canny_aperture != 7)
    return bad("sketch: canny_aperture must be 3, 5 or 7");
  if (o.blur_kernel < 1 || o.blur_kernel % 2 == 0)
    return bad("sketch: blur_kernel must be odd and >= 1");
  if (o.dilate_kernel < 1 || o.dilate_iterations < 0)
    return bad("sketch: dilate_kernel >= 1, iterations >= 0");
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat gray, to_gray8(image, "object sketch"));
  cv::Mat edges;
  cv::Canny(gray, edges, o.canny_low, o.canny_high, o.canny_aperture);
  if (o.blur_kernel > 1)
    cv::GaussianBlur(edges, edges, cv::Size(o.blur_kernel, o.blur_kernel), o.blur_sigma);
  if (o.dilate_kernel > 1 && o.dilate_iterations > 0)
    cv::dilate(
        edges, edges,
        cv::getStructuringElement(cv::MORPH_RECT, cv::Size(o.dilate_kernel, o.dilate_kernel)),
        cv::Point(-1, -1), o.dilate_iterations);
  cv::Mat sketch;
  cv::threshold(edges, sketch, 0, 255,
                cv::THRESH_BINARY_INV);  // line (> 0) -> 0, background -> 255
  sketch = pad_square_white(sketch);
  cv::Mat out;
  cv::resize(sketch, out, cv::Size(o.size, o.size), 0, 0,
             sketch.rows > o.size ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

Result<cv::Mat> read_image(const std::string& path) {
  if (!std::filesystem::exists(path))
    return make_error(ErrorCode::kIo, "image '" + path + "' does not exist");
  cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (m.empty()) return make_error(ErrorCode::kIo, "image '" + path + "' could not be decoded");
  return m;
}

Status write_image(const std::string& path, const cv::Mat& image) {
  if (image.empty()) return bad("write_image: empty image for '" + path + "'");
  std::vector<uint8_t> bytes;
  const std::string ext = std::filesystem::path(path).extension().string();
  try {
    if (!cv::imencode(ext.empty() ? ".png" : ext, image, bytes))
      return make_error(ErrorCode::kIo, "could not encode '" + path + "'");
  } catch (const cv::Exception& e) {
    return make_error(ErrorCode::kInvalidArgument, "could not encode '" + path + "': " + e.what());
  }
  return write_file_atomically(path, bytes.data(), bytes.size());
}

Result<cv::Mat> conform_sketch(const cv::Mat& sketch, int size, std::string* note) {
  if (size < 8 || size > 8192) return bad("sketch: size must be in [8, 8192]");
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat gray, to_gray8(sketch, "sketch"));
  if (gray.rows == size && gray.cols == size) return gray;
  if (note)
    *note = "sketch is " + std::to_string(gray.cols) + "x" + std::to_string(gray.rows) +
            ", resized to " + std::to_string(size) + "x" + std::to_string(size);
  cv::Mat sq = pad_square_white(gray), out;
  cv::resize(sq, out, cv::Size(size, size), 0, 0,
             sq.rows > size ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

int point_to_cell(cv::Point2f p, int width, int height, int grid) {
  const int cx = std::clamp(static_cast<int>(std::floor(p.x * grid / width)), 0, grid - 1);
  const int cy = std::clamp(static_cast<int>(std::floor(p.y * grid / height)), 0, grid - 1);
  return cy * grid + cx;
}

Result<SketchCorners> sketch_corners(const cv::Mat& sketch, const CornerOptions& o) {
  if (o.max_corners < 1 || o.max_corners > 4096)
    return bad("corners: max_corners must be in [1, 4096]");
  if (!(o.quality_level > 0 && o.quality_level < 1))
    return bad("corners: quality_level must be in (0, 1)");
  if (o.min_distance < 0 || o.block_size < 1 || o.grid < 1)
    return bad("corners: bad min_distance/block_size/grid");
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat gray, to_gray8(sketch, "corners"));
  SketchCorners out;
  double lo = 0, hi = 0;
  cv::minMaxLoc(gray, &lo, &hi);
  if (lo == hi) return out;  // blank sketch: no corner
  std::vector<cv::Point2f> pts;
  cv::goodFeaturesToTrack(gray, pts, o.max_corners, o.quality_level, o.min_distance, cv::noArray(),
                          o.block_size, o.use_harris, o.harris_k);
  out.points = pts;
  for (const auto& p : pts) {
    const int c = point_to_cell(p, gray.cols, gray.rows, o.grid);
    out.cells.push_back(c);
    if (std::find(out.unique_cells.begin(), out.unique_cells.end(), c) == out.unique_cells.end())
      out.unique_cells.push_back(c);
  }
  return out;
}

}  // namespace grasprt::diffusion
