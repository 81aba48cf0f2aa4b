// A synthetic object image for demos and tests: a mug seen from the side
// (body, rim ellipse, handle), shaded gray on white, drawn with OpenCV. It
// stands in for a photo until real data ships; models/data/sample_mug.png
// and sample_mug_sketch.png are made from it (see tests/diffusion/
// test_object_sketch.cpp, GRASPRT_REGENERATE_SAMPLES=1).
#pragma once

#include <string>

#include <opencv2/core.hpp>

namespace grasprt::diffusion {

// 8-bit BGR, size x size (size >= 32).
cv::Mat draw_sample_mug(int size = 256);

// The README's sample instruction (GraspControl Table II, template 5).
inline const char* sample_instruction() {
  return "Please grasp the mug to pour water, ensuring that it can be grasped from the handle "
         "upper-right.";
}

}  // namespace grasprt::diffusion
