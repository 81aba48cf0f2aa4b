// The shipped parametric two-finger gripper (Franka-Hand-like) and the
// finger-tip key points of any gripper model.
//
// Model frame (metres): origin at the centre of the mounting flange's back
// face; +z is the approach direction (flange -> palm -> finger tips); x is
// the closing axis (the fingers move along x); y = z x x. The parts are
// closed boxes / a cylinder, unioned by overlap (not boolean-merged):
//   flange  cylinder, radius flange_radius, z in [0, flange_height]
//   palm    box |x| <= palm_width/2, |y| <= palm_depth/2,
//           z in [flange_height, flange_height + palm_height]
//   fingers boxes of finger_thickness (x) x finger_width (y) x finger_length
//           (z) hanging below the palm, inner faces at x = +-opening/2.
// Defaults follow the Franka Hand's datasheet figures (80 mm max stroke,
// ~204 mm wide, ~58 mm palm, ~45 mm fingers, TCP ~103 mm from the flange).
#pragma once

#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

struct GripperDimensions {
  double palm_width = 0.204;
  double palm_depth = 0.063;
  double palm_height = 0.058;
  double flange_radius = 0.0315;
  double flange_height = 0.006;
  double finger_length = 0.0454;
  double finger_width = 0.020;
  double finger_thickness = 0.018;
  double opening = 0.080;  // gap between the finger pads, 0 .. 0.08 for the real hand
};

// Errors: kInvalidArgument naming the first non-positive / inconsistent
// dimension (opening may be 0; fingers must fit under the palm).
Result<TriangleMesh> make_gripper_mesh(const GripperDimensions& dims);

// Distance between the finger-tip key points of the shipped model:
// the two tip regions are symmetric slabs, so their centroids sit at the
// finger centres: opening + finger_thickness.
inline double gripper_tip_distance(const GripperDimensions& d) {
  return d.opening + d.finger_thickness;
}

// Finger-tip key points of a gripper model, in its own frame: the points
// within `tip_depth` of the farthest extent along `approach` (the subsets
// farthest from the centroid along the approach direction; plain Euclidean
// distance would pick the palm's corners on a Franka-like hand) are split
// into two clusters by 2-means along their principal axis; p1, p2 are the
// cluster centroids ordered so that p1 has the smaller coordinate along that
// axis. Errors: kInvalidArgument if either cluster is empty.
struct FingerTips {
  Eigen::Vector3d centroid;  // of all model points
  Eigen::Vector3d p1, p2;
};
Result<FingerTips> finger_tips(const std::vector<Eigen::Vector3d>& model_points,
                               const Eigen::Vector3d& approach, double tip_depth);

}  // namespace grasprt::registration
