#include "models/diffusion/sample_object.hpp"

#include <algorithm>
#include <opencv2/imgproc.hpp>

namespace grasprt::diffusion {

cv::Mat draw_sample_mug(int size) {
  size = std::max(size, 32);
  cv::Mat img(size, size, CV_8UC3, cv::Scalar(255, 255, 255));
  const double s = size / 256.0;
  auto P = [&](double x, double y) {
    return cv::Point(static_cast<int>(x * s), static_cast<int>(y * s));
  };
  auto S = [&](double w, double h) {
    return cv::Size(static_cast<int>(w * s), static_cast<int>(h * s));
  };
  const cv::Scalar body(150, 160, 175), dark(60, 60, 70), inner(110, 115, 125);
  const int lw = std::max(1, static_cast<int>(3 * s));
  // Handle: a thick ring on the right, drawn first so the body covers its left half.
  cv::ellipse(img, P(172, 130), S(34, 42), 0, -90, 90, dark, static_cast<int>(18 * s) + 2 * lw,
              cv::LINE_AA);
  cv::ellipse(img, P(172, 130), S(34, 42), 0, -90, 90, body, static_cast<int>(18 * s), cv::LINE_AA);
  // Body: rectangle with an elliptic bottom.
  cv::rectangle(img, P(70, 70), P(176, 196), body, cv::FILLED);
  cv::ellipse(img, P(123, 196), S(53, 14), 0, 0, 180, body, cv::FILLED, cv::LINE_AA);
  cv::line(img, P(70, 70), P(70, 196), dark, lw, cv::LINE_AA);
  cv::line(img, P(176, 70), P(176, 196), dark, lw, cv::LINE_AA);
  cv::ellipse(img, P(123, 196), S(53, 14), 0, 0, 180, dark, lw, cv::LINE_AA);
  // Rim: the opening seen slightly from above.
  cv::ellipse(img, P(123, 70), S(53, 14), 0, 0, 360, inner, cv::FILLED, cv::LINE_AA);
  cv::ellipse(img, P(123, 70), S(53, 14), 0, 0, 360, dark, lw, cv::LINE_AA);
  // A shading band, so the sketch has interior detail like a photo's highlight.
  cv::rectangle(img, P(92, 90), P(104, 180), cv::Scalar(205, 210, 220), cv::FILLED);
  return img;
}

}  // namespace grasprt::diffusion
